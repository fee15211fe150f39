// Float sums that stay accurate over large planes, shared by the norms (nn_ops.cpp) and conv2d's
// bias gradient (conv_f32.cpp): vectorised float lanes over blocks of 4096, the blocks added in
// double. The lane order is fixed at compile time, so a sum is the same at any thread count.
#pragma once

#include <algorithm>
#include <cstdint>

namespace pnp {

template <class T>
inline double block_sum(const T* p, int64_t n) {
  double total = 0;
  for (int64_t i0 = 0; i0 < n; i0 += 4096) {
    const int64_t m = std::min<int64_t>(4096, n - i0);
    T acc = 0;
#pragma omp simd reduction(+ : acc)
    for (int64_t i = 0; i < m; ++i) acc += p[i0 + i];
    total += double(acc);
  }
  return total;
}

template <class T>
inline double block_sq_dev(const T* p, int64_t n, T mean) {
  double total = 0;
  for (int64_t i0 = 0; i0 < n; i0 += 4096) {
    const int64_t m = std::min<int64_t>(4096, n - i0);
    T acc = 0;
#pragma omp simd reduction(+ : acc)
    for (int64_t i = 0; i < m; ++i) acc += (p[i0 + i] - mean) * (p[i0 + i] - mean);
    total += double(acc);
  }
  return total;
}

template <class T>
inline double block_dot(const T* a, const T* b, int64_t n) {
  double total = 0;
  for (int64_t i0 = 0; i0 < n; i0 += 4096) {
    const int64_t m = std::min<int64_t>(4096, n - i0);
    T acc = 0;
#pragma omp simd reduction(+ : acc)
    for (int64_t i = 0; i < m; ++i) acc += a[i0 + i] * b[i0 + i];
    total += double(acc);
  }
  return total;
}

}  // namespace pnp
