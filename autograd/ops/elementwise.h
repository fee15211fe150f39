// Elementwise ops on Vars. Binary ops broadcast (numpy rules); their backward computes the
// gradient at the broadcast shape and GradSink::add sums it back to each input's shape.
//
//   add      y = a + b            da = g            db = g
//   sub      y = a - b            da = g            db = -g
//   mul      y = a * b            da = g b          db = g a
//   div      y = a / b            da = g / b        db = -g y / b
//   neg      y = -x               dx = -g
//   exp      y = e^x              dx = g y
//   log      y = ln x             dx = g / x
//   sqrt     y = sqrt x           dx = g / (2 y)
//   pow      y = x^p (p scalar)   dx = g p x^(p-1)
//   abs      y = |x|              dx = g sign(x)                (0 at x = 0)
//   clamp    y = min(max(x,lo),hi) dx = g [lo <= x <= hi]
//   relu     y = max(x, 0)        dx = g [x > 0]
//   leaky_relu y = x>0 ? x : s x  dx = g (x > 0 ? 1 : s)
//   sigmoid  y = 1/(1+e^-x)       dx = g y (1 - y)
//   tanh     y = tanh x           dx = g (1 - y^2)
//   softplus y = log(1+e^(b x))/b (x if b x > threshold)   dx = g sigmoid(b x)
//   add_n      y = ((x0 + x1) + x2) + ...   (one shape, no broadcasting)   dx_k = g
//   add_n_relu y = relu(add_n(xs))          dx_k = g [y > 0]
//              one pass over memory instead of one per add; the same bits as the chain of adds
//              (and relu) it replaces
#pragma once

#include "autograd/var.h"

namespace pnp {

template <class T>
Var<T> add(const Var<T>& a, const Var<T>& b);
template <class T>
Var<T> sub(const Var<T>& a, const Var<T>& b);
template <class T>
Var<T> mul(const Var<T>& a, const Var<T>& b);
template <class T>
Var<T> div(const Var<T>& a, const Var<T>& b);

template <class T>
Var<T> add_n(const std::vector<Var<T>>& xs);
template <class T>
Var<T> add_n_relu(const std::vector<Var<T>>& xs);

template <class T>
Var<T> neg(const Var<T>& x);
template <class T>
Var<T> add_scalar(const Var<T>& x, double s);  // x + s
template <class T>
Var<T> mul_scalar(const Var<T>& x, double s);  // x * s
template <class T>
Var<T> rsub_scalar(const Var<T>& x, double s);  // s - x
template <class T>
Var<T> rdiv_scalar(const Var<T>& x, double s);  // s / x

template <class T>
Var<T> exp(const Var<T>& x);
template <class T>
Var<T> log(const Var<T>& x);
template <class T>
Var<T> sqrt(const Var<T>& x);
template <class T>
Var<T> pow(const Var<T>& x, double exponent);
template <class T>
Var<T> abs(const Var<T>& x);
template <class T>
Var<T> clamp(const Var<T>& x, double lo, double hi);
template <class T>
Var<T> relu(const Var<T>& x);
template <class T>
Var<T> leaky_relu(const Var<T>& x, double negative_slope = 0.01);
template <class T>
Var<T> sigmoid(const Var<T>& x);
template <class T>
Var<T> tanh(const Var<T>& x);
template <class T>
Var<T> softplus(const Var<T>& x, double beta = 1.0, double threshold = 20.0);

template <class T>
Var<T> operator+(const Var<T>& a, const Var<T>& b) {
  return add(a, b);
}
template <class T>
Var<T> operator-(const Var<T>& a, const Var<T>& b) {
  return sub(a, b);
}
template <class T>
Var<T> operator*(const Var<T>& a, const Var<T>& b) {
  return mul(a, b);
}
template <class T>
Var<T> operator/(const Var<T>& a, const Var<T>& b) {
  return div(a, b);
}
template <class T>
Var<T> operator-(const Var<T>& x) {
  return neg(x);
}
template <class T>
Var<T> operator+(const Var<T>& x, double s) {
  return add_scalar(x, s);
}
template <class T>
Var<T> operator+(double s, const Var<T>& x) {
  return add_scalar(x, s);
}
template <class T>
Var<T> operator-(const Var<T>& x, double s) {
  return add_scalar(x, -s);
}
template <class T>
Var<T> operator-(double s, const Var<T>& x) {
  return rsub_scalar(x, s);
}
template <class T>
Var<T> operator*(const Var<T>& x, double s) {
  return mul_scalar(x, s);
}
template <class T>
Var<T> operator*(double s, const Var<T>& x) {
  return mul_scalar(x, s);
}
template <class T>
Var<T> operator/(const Var<T>& x, double s) {
  return mul_scalar(x, 1.0 / s);
}
template <class T>
Var<T> operator/(double s, const Var<T>& x) {
  return rdiv_scalar(x, s);
}

// Plain-tensor helpers the ops share (no autograd).
// out[i] = f(a[i]) over the whole tensor.
template <class T, class F>
Tensor<T> map_tensor(const Tensor<T>& a, F f) {
  Tensor<T> out = Tensor<T>::empty(a.shape());
  const T* src = a.data();
  T* dst = out.data();
  const int64_t n = a.numel();
#pragma omp parallel for simd if (n > (1 << 16))
  for (int64_t i = 0; i < n; ++i) dst[i] = f(src[i]);
  return out;
}

// out[i] = f(a[i], b[i]) for tensors of one shape.
template <class T, class F>
Tensor<T> zip_tensor(const Tensor<T>& a, const Tensor<T>& b, F f) {
  Tensor<T> out = Tensor<T>::empty(a.shape());
  const T* pa = a.data();
  const T* pb = b.data();
  T* dst = out.data();
  const int64_t n = a.numel();
#pragma omp parallel for simd if (n > (1 << 16))
  for (int64_t i = 0; i < n; ++i) dst[i] = f(pa[i], pb[i]);
  return out;
}

// f applied over the broadcast of a and b, giving a tensor of `out_shape`.
template <class T, class F>
Tensor<T> broadcast_zip(const Tensor<T>& a, const Tensor<T>& b, const Shape& out_shape, F f) {
  if (a.shape() == out_shape && b.shape() == out_shape) return zip_tensor(a, b, f);
  Tensor<T> out = Tensor<T>::empty(out_shape);
  const int64_t n = out.numel();
  T* dst = out.data();
  const T* pa = a.data();
  const T* pb = b.data();
  if (b.numel() == 1 && a.shape() == out_shape) {
    const T bv = pb[0];
    for (int64_t i = 0; i < n; ++i) dst[i] = f(pa[i], bv);
    return out;
  }
  if (a.numel() == 1 && b.shape() == out_shape) {
    const T av = pa[0];
    for (int64_t i = 0; i < n; ++i) dst[i] = f(av, pb[i]);
    return out;
  }
  const std::vector<int64_t> sa = broadcast_strides(a.shape(), out_shape);
  const std::vector<int64_t> sb = broadcast_strides(b.shape(), out_shape);
  const int64_t rank = int64_t(out_shape.size());
  const int64_t inner = out_shape.back();
  const int64_t ia = sa.back(), ib = sb.back();
  const int64_t rows = inner ? n / inner : 0;
  std::vector<int64_t> index(size_t(rank - 1), 0);
  for (int64_t r = 0; r < rows; ++r) {
    int64_t oa = 0, ob = 0;
    for (int64_t d = 0; d < rank - 1; ++d) {
      oa += index[size_t(d)] * sa[size_t(d)];
      ob += index[size_t(d)] * sb[size_t(d)];
    }
    T* row = dst + r * inner;
    for (int64_t j = 0; j < inner; ++j) row[j] = f(pa[oa + j * ia], pb[ob + j * ib]);
    for (int64_t d = rank - 2; d >= 0; --d) {
      if (++index[size_t(d)] < out_shape[size_t(d)]) break;
      index[size_t(d)] = 0;
    }
  }
  return out;
}

// `a` expanded (copied) to `out_shape`, which it must broadcast to.
template <class T>
Tensor<T> expand_tensor(const Tensor<T>& a, const Shape& out_shape) {
  if (a.shape() == out_shape) return a;
  Tensor<T> zero = Tensor<T>::zeros({1});
  return broadcast_zip(a, zero, out_shape, [](T x, T) { return x; });
}

}  // namespace pnp
