// Pooling and upsampling; semantics in pool.h.
#include "autograd/ops/pool.h"

#include <algorithm>
#include <cstring>
#include <limits>

#include "autograd/error.h"
#include "autograd/profiler.h"

namespace pnp {

namespace {
void check_nchw(const Shape& s, const char* op) { PNP_CHECK(s.size() == 4, op, ": input must be [N, C, H, W], got ", shape_str(s)); }
}  // namespace

template <class T>
Var<T> max_pool2d(const Var<T>& x, int64_t kernel, int64_t stride, int64_t padding) {
  PNP_PROFILE_OP("max_pool2d");
  check_nchw(x.shape(), "max_pool2d");
  if (stride <= 0) stride = kernel;
  PNP_CHECK(kernel > 0 && padding >= 0 && 2 * padding <= kernel, "max_pool2d: kernel ", kernel, " with padding ", padding,
            " (padding must be at most half the kernel)");
  const int64_t planes = x.size(0) * x.size(1), h = x.size(2), w = x.size(3);
  const int64_t ho = (h + 2 * padding - kernel) / stride + 1, wo = (w + 2 * padding - kernel) / stride + 1;
  PNP_CHECK(ho > 0 && wo > 0, "max_pool2d: kernel ", kernel, " does not fit input ", shape_str(x.shape()));
  Tensor<T> y = Tensor<T>::empty({x.size(0), x.size(1), ho, wo});
  IndexTensor arg = IndexTensor::empty({planes * ho * wo});  // flat position within the plane
  const T* px = x.value().data();
#pragma omp parallel for if (planes * ho * wo > (1 << 14))
  for (int64_t pl = 0; pl < planes; ++pl) {
    const T* plane = px + pl * h * w;
    for (int64_t i = 0; i < ho; ++i)
      for (int64_t j = 0; j < wo; ++j) {
        T best = -std::numeric_limits<T>::infinity();
        int64_t where = -1;
        for (int64_t a = 0; a < kernel; ++a) {
          const int64_t ih = i * stride - padding + a;
          if (ih < 0 || ih >= h) continue;
          for (int64_t b = 0; b < kernel; ++b) {
            const int64_t iw = j * stride - padding + b;
            if (iw < 0 || iw >= w) continue;
            const T v = plane[ih * w + iw];
            if (where < 0 || v > best) best = v, where = ih * w + iw;
          }
        }
        y[(pl * ho + i) * wo + j] = best;
        arg[(pl * ho + i) * wo + j] = where;
      }
  }
  Shape in_shape = x.shape();
  return record_op<T>("max_pool2d", std::move(y), {&x}, [in_shape, arg, h, w, ho, wo](const Tensor<T>& g, GradSink<T>& sink) {
    Tensor<T> dx = Tensor<T>::zeros(in_shape);
    const int64_t planes_ = in_shape[0] * in_shape[1];
    for (int64_t pl = 0; pl < planes_; ++pl)
      for (int64_t q = 0; q < ho * wo; ++q) dx[pl * h * w + arg[pl * ho * wo + q]] += g[pl * ho * wo + q];
    sink.add(0, std::move(dx));
  });
}

template <class T>
Var<T> upsample_nearest(const Var<T>& x, int64_t factor) {
  PNP_PROFILE_OP("upsample_nearest");
  check_nchw(x.shape(), "upsample_nearest");
  PNP_CHECK(factor >= 1, "upsample_nearest: factor must be >= 1, got ", factor);
  const int64_t planes = x.size(0) * x.size(1), h = x.size(2), w = x.size(3), ho = h * factor, wo = w * factor;
  Tensor<T> y = Tensor<T>::empty({x.size(0), x.size(1), ho, wo});
  const T* px = x.value().data();
  // Each source row is widened once, then copied to the other factor - 1 output rows (no
  // per-element division).
#pragma omp parallel for if (planes * ho * wo > (1 << 15))
  for (int64_t pl = 0; pl < planes; ++pl)
    for (int64_t r = 0; r < h; ++r) {
      const T* src = px + (pl * h + r) * w;
      T* first = y.data() + (pl * ho + r * factor) * wo;
      for (int64_t k = 0; k < w; ++k)
        for (int64_t t = 0; t < factor; ++t) first[k * factor + t] = src[k];
      for (int64_t t = 1; t < factor; ++t) std::memcpy(first + t * wo, first, size_t(wo) * sizeof(T));
    }
  Shape in_shape = x.shape();
  return record_op<T>("upsample_nearest", std::move(y), {&x},
                      [in_shape, factor, planes, h, w, ho, wo](const Tensor<T>& g, GradSink<T>& sink) {
                        Tensor<T> dx = Tensor<T>::zeros(in_shape);
#pragma omp parallel for if (planes * ho * wo > (1 << 15))
                        for (int64_t pl = 0; pl < planes; ++pl)
                          for (int64_t i = 0; i < ho; ++i) {
                            // The same additions in the same order as dst[j / factor] += src[j] over j.
                            const T* src = g.data() + (pl * ho + i) * wo;
                            T* dst = dx.data() + (pl * h + i / factor) * w;
                            for (int64_t k = 0; k < w; ++k) {
                              T acc = dst[k];
                              for (int64_t t = 0; t < factor; ++t) acc += src[k * factor + t];
                              dst[k] = acc;
                            }
                          }
                        sink.add(0, std::move(dx));
                      });
}

namespace {
// For each output index along one axis: the two source indices and the weight of the second.
struct LerpTable {
  std::vector<int64_t> i0, i1;
  std::vector<double> t;
};

LerpTable lerp_table(int64_t in, int64_t out, bool align_corners) {
  LerpTable tab;
  tab.i0.resize(size_t(out)), tab.i1.resize(size_t(out)), tab.t.resize(size_t(out));
  for (int64_t o = 0; o < out; ++o) {
    double src;
    if (align_corners)
      src = out > 1 ? double(o) * double(in - 1) / double(out - 1) : 0.0;
    else
      src = std::max(0.0, (double(o) + 0.5) * double(in) / double(out) - 0.5);
    const int64_t i0 = std::min<int64_t>(int64_t(src), in - 1);
    tab.i0[size_t(o)] = i0;
    tab.i1[size_t(o)] = std::min<int64_t>(i0 + 1, in - 1);
    tab.t[size_t(o)] = src - double(i0);
  }
  return tab;
}
}  // namespace

template <class T>
Var<T> upsample_bilinear(const Var<T>& x, int64_t factor, bool align_corners) {
  PNP_PROFILE_OP("upsample_bilinear");
  check_nchw(x.shape(), "upsample_bilinear");
  PNP_CHECK(factor >= 1, "upsample_bilinear: factor must be >= 1, got ", factor);
  const int64_t planes = x.size(0) * x.size(1), h = x.size(2), w = x.size(3), ho = h * factor, wo = w * factor;
  const LerpTable rows = lerp_table(h, ho, align_corners), cols = lerp_table(w, wo, align_corners);
  Tensor<T> y = Tensor<T>::empty({x.size(0), x.size(1), ho, wo});
  const T* px = x.value().data();
#pragma omp parallel for if (planes * ho * wo > (1 << 15))
  for (int64_t pl = 0; pl < planes; ++pl)
    for (int64_t i = 0; i < ho; ++i) {
      const T* r0 = px + (pl * h + rows.i0[size_t(i)]) * w;
      const T* r1 = px + (pl * h + rows.i1[size_t(i)]) * w;
      const T ty = T(rows.t[size_t(i)]);
      T* dst = y.data() + (pl * ho + i) * wo;
      for (int64_t j = 0; j < wo; ++j) {
        const int64_t j0 = cols.i0[size_t(j)], j1 = cols.i1[size_t(j)];
        const T tx = T(cols.t[size_t(j)]);
        const T top = r0[j0] + (r0[j1] - r0[j0]) * tx, bottom = r1[j0] + (r1[j1] - r1[j0]) * tx;
        dst[j] = top + (bottom - top) * ty;
      }
    }
  Shape in_shape = x.shape();
  return record_op<T>("upsample_bilinear", std::move(y), {&x},
                      [in_shape, rows, cols, planes, h, w, ho, wo](const Tensor<T>& g, GradSink<T>& sink) {
                        Tensor<T> dx = Tensor<T>::zeros(in_shape);
#pragma omp parallel for if (planes * ho * wo > (1 << 15))
                        for (int64_t pl = 0; pl < planes; ++pl)
                          for (int64_t i = 0; i < ho; ++i) {
                            T* r0 = dx.data() + (pl * h + rows.i0[size_t(i)]) * w;
                            T* r1 = dx.data() + (pl * h + rows.i1[size_t(i)]) * w;
                            const T ty = T(rows.t[size_t(i)]);
                            const T* src = g.data() + (pl * ho + i) * wo;
                            for (int64_t j = 0; j < wo; ++j) {
                              const int64_t j0 = cols.i0[size_t(j)], j1 = cols.i1[size_t(j)];
                              const T tx = T(cols.t[size_t(j)]);
                              const T gv = src[j];
                              r0[j0] += gv * (1 - ty) * (1 - tx);
                              r0[j1] += gv * (1 - ty) * tx;
                              r1[j0] += gv * ty * (1 - tx);
                              r1[j1] += gv * ty * tx;
                            }
                          }
                        sink.add(0, std::move(dx));
                      });
}

#define PNP_INSTANTIATE_POOL(T)                                         \
  template Var<T> max_pool2d(const Var<T>&, int64_t, int64_t, int64_t); \
  template Var<T> upsample_nearest(const Var<T>&, int64_t);             \
  template Var<T> upsample_bilinear(const Var<T>&, int64_t, bool);
PNP_INSTANTIATE_POOL(float)
PNP_INSTANTIATE_POOL(double)

}  // namespace pnp
