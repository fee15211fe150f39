// Elementwise ops; formulas in elementwise.h.
#include "autograd/ops/elementwise.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "autograd/error.h"
#include "autograd/profiler.h"

namespace pnp {

template <class T>
Var<T> add(const Var<T>& a, const Var<T>& b) {
  PNP_PROFILE_OP("add");
  const Shape out_shape = broadcast_shapes(a.shape(), b.shape(), "add");
  Tensor<T> y = broadcast_zip(a.value(), b.value(), out_shape, [](T x, T z) { return x + z; });
  return record_op<T>("add", std::move(y), {&a, &b}, [](const Tensor<T>& g, GradSink<T>& sink) {
    sink.add(0, g);
    sink.add(1, g);
  });
}

namespace {

template <class T>
Var<T> add_n_impl(const char* op, const std::vector<Var<T>>& xs, bool relu_after) {
  PNP_CHECK(!xs.empty(), op, ": no inputs");
  for (const Var<T>& x : xs)
    PNP_CHECK(x.shape() == xs[0].shape(), op, ": every input must have one shape (no broadcasting): ", shape_str(xs[0].shape()), " and ",
              shape_str(x.shape()));
  Tensor<T> y = Tensor<T>::empty(xs[0].shape());  // the inputs' shape
  const int64_t n = y.numel(), chunk = 4096;
  T* py = y.data();
#pragma omp parallel for if (n > (1 << 16))
  for (int64_t c0 = 0; c0 < n; c0 += chunk) {  // a chunk stays in L1 while every input is added in turn
    const int64_t m = std::min(chunk, n - c0);
    T* dst = py + c0;
    std::memcpy(dst, xs[0].value().data() + c0, size_t(m) * sizeof(T));
    for (size_t k = 1; k < xs.size(); ++k) {
      const T* src = xs[k].value().data() + c0;
#pragma omp simd
      for (int64_t i = 0; i < m; ++i) dst[i] += src[i];
    }
    if (relu_after) {
#pragma omp simd
      for (int64_t i = 0; i < m; ++i) dst[i] = dst[i] > T(0) ? dst[i] : T(0);
    }
  }
  const size_t count = xs.size();
  Tensor<T> yv = relu_after ? y : Tensor<T>();
  return record_op<T>(op, std::move(y), xs, [count, yv](const Tensor<T>& g, GradSink<T>& sink) mutable {
    Tensor<T> dx = g;
    if (yv.defined()) {  // relu's backward: g [y > 0], as relu computes it
      // The saved output, when nothing else holds it, is read one element before dx overwrites
      // it there (Note [Memory reuse]).
      const T* pv = yv.data();
      dx = yv.storage_use_count() == 1 ? std::move(yv) : Tensor<T>::empty(g.shape());
      const T* pg = g.data();
      T* pd = dx.data();
      const int64_t total = g.numel();
#pragma omp parallel for simd if (total > (1 << 16))
      for (int64_t i = 0; i < total; ++i) pd[i] = pg[i] * T(pv[i] > T(0));
    }
    for (size_t k = 0; k + 1 < count; ++k) sink.add(k, static_cast<const Tensor<T>&>(dx));
    sink.add(count - 1, std::move(dx));
  });
}

}  // namespace

template <class T>
Var<T> add_n(const std::vector<Var<T>>& xs) {
  PNP_PROFILE_OP("add_n");
  return add_n_impl("add_n", xs, false);
}

template <class T>
Var<T> add_n_relu(const std::vector<Var<T>>& xs) {
  PNP_PROFILE_OP("add_n_relu");
  return add_n_impl("add_n_relu", xs, true);
}

template <class T>
Var<T> sub(const Var<T>& a, const Var<T>& b) {
  PNP_PROFILE_OP("sub");
  const Shape out_shape = broadcast_shapes(a.shape(), b.shape(), "sub");
  Tensor<T> y = broadcast_zip(a.value(), b.value(), out_shape, [](T x, T z) { return x - z; });
  return record_op<T>("sub", std::move(y), {&a, &b}, [](const Tensor<T>& g, GradSink<T>& sink) {
    sink.add(0, g);
    if (sink.needs(1)) sink.add(1, map_tensor(g, [](T v) { return -v; }));
  });
}

template <class T>
Var<T> mul(const Var<T>& a, const Var<T>& b) {
  PNP_PROFILE_OP("mul");
  const Shape out_shape = broadcast_shapes(a.shape(), b.shape(), "mul");
  Tensor<T> y = broadcast_zip(a.value(), b.value(), out_shape, [](T x, T z) { return x * z; });
  const bool need_a = a.requires_grad(), need_b = b.requires_grad();
  Tensor<T> av = need_b ? a.value() : Tensor<T>(), bv = need_a ? b.value() : Tensor<T>();
  return record_op<T>("mul", std::move(y), {&a, &b}, [av, bv](const Tensor<T>& g, GradSink<T>& sink) {
    auto times = [](T x, T z) { return x * z; };
    if (sink.needs(0)) sink.add(0, broadcast_zip(g, bv, g.shape(), times));
    if (sink.needs(1)) sink.add(1, broadcast_zip(g, av, g.shape(), times));
  });
}

template <class T>
Var<T> div(const Var<T>& a, const Var<T>& b) {
  PNP_PROFILE_OP("div");
  const Shape out_shape = broadcast_shapes(a.shape(), b.shape(), "div");
  Tensor<T> y = broadcast_zip(a.value(), b.value(), out_shape, [](T x, T z) { return x / z; });
  Tensor<T> bv = b.value(), yv = b.requires_grad() ? y : Tensor<T>();
  return record_op<T>("div", std::move(y), {&a, &b}, [bv, yv](const Tensor<T>& g, GradSink<T>& sink) {
    if (sink.needs(0)) sink.add(0, broadcast_zip(g, bv, g.shape(), [](T x, T z) { return x / z; }));
    if (sink.needs(1)) {
      Tensor<T> gy = zip_tensor(g, yv, [](T x, T z) { return -x * z; });
      sink.add(1, broadcast_zip(gy, bv, g.shape(), [](T x, T z) { return x / z; }));
    }
  });
}

// A unary op whose derivative is a function of (x, y): dx = g * deriv(x, y). Only the values
// the derivative reads are saved (Saves::X, Saves::Y, both, or none).
enum Saves { kNone = 0, kX = 1, kY = 2, kXY = 3 };

// dx[i] = g[i] * deriv(x[i], y[i]) over [0, n): a plain loop the compiler vectorises (the
// OpenMP region only splits it into chunks; inside one, vectorisation was lost).
template <class T, class D>
static void chain_rule(const T* __restrict g, const T* __restrict x, const T* __restrict y, T* __restrict dx, int64_t n, const D& deriv) {
  for (int64_t i = 0; i < n; ++i) dx[i] = g[i] * deriv(x[i], y[i]);
}

template <class T, class F, class D>
static Var<T> unary_op(const char* op, const Var<T>& x, F f, D deriv, Saves saves) {
  PNP_PROFILE_OP(op);
  Tensor<T> y = map_tensor(x.value(), f);
  if (!any_requires_grad<T>({&x})) return Var<T>(std::move(y));
  Tensor<T> xv = saves & kX ? x.value() : Tensor<T>(), yv = saves & kY ? y : Tensor<T>();
  return record_op<T>(op, std::move(y), {&x}, [xv, yv, deriv](const Tensor<T>& g, GradSink<T>& sink) {
    Tensor<T> dx = Tensor<T>::empty(g.shape());
    const T* pg = g.data();
    // A value the derivative does not read points at g (any readable buffer of the right
    // length), so the loop has no branches and vectorises.
    const T* px = xv.defined() ? xv.data() : pg;
    const T* py = yv.defined() ? yv.data() : pg;
    T* pd = dx.data();
    const int64_t n = g.numel(), chunk = 1 << 15;
#pragma omp parallel for if (n > 2 * chunk)
    for (int64_t c0 = 0; c0 < n; c0 += chunk) chain_rule(pg + c0, px + c0, py + c0, pd + c0, std::min(chunk, n - c0), deriv);
    sink.add(0, std::move(dx));
  });
}

template <class T>
Var<T> neg(const Var<T>& x) {
  return unary_op(
      "neg", x, [](T v) { return -v; }, [](T, T) { return T(-1); }, kNone);
}

template <class T>
Var<T> add_scalar(const Var<T>& x, double s) {
  PNP_PROFILE_OP("add_scalar");
  const T c = T(s);
  return record_op<T>("add_scalar", map_tensor(x.value(), [c](T v) { return v + c; }), {&x},
                      [](const Tensor<T>& g, GradSink<T>& sink) { sink.add(0, g); });
}

template <class T>
Var<T> mul_scalar(const Var<T>& x, double s) {
  PNP_PROFILE_OP("mul_scalar");
  const T c = T(s);
  return record_op<T>("mul_scalar", map_tensor(x.value(), [c](T v) { return v * c; }), {&x},
                      [c](const Tensor<T>& g, GradSink<T>& sink) { sink.add(0, map_tensor(g, [c](T v) { return v * c; })); });
}

template <class T>
Var<T> rsub_scalar(const Var<T>& x, double s) {
  const T c = T(s);
  return unary_op(
      "rsub_scalar", x, [c](T v) { return c - v; }, [](T, T) { return T(-1); }, kNone);
}

template <class T>
Var<T> rdiv_scalar(const Var<T>& x, double s) {
  const T c = T(s);
  return unary_op(
      "rdiv_scalar", x, [c](T v) { return c / v; }, [](T v, T y) { return -y / v; }, kXY);
}

template <class T>
Var<T> exp(const Var<T>& x) {
  return unary_op(
      "exp", x, [](T v) { return std::exp(v); }, [](T, T y) { return y; }, kY);
}

template <class T>
Var<T> log(const Var<T>& x) {
  return unary_op(
      "log", x, [](T v) { return std::log(v); }, [](T v, T) { return T(1) / v; }, kX);
}

template <class T>
Var<T> sqrt(const Var<T>& x) {
  return unary_op(
      "sqrt", x, [](T v) { return std::sqrt(v); }, [](T, T y) { return T(0.5) / y; }, kY);
}

template <class T>
Var<T> pow(const Var<T>& x, double exponent) {
  const T p = T(exponent);
  return unary_op(
      "pow", x, [p](T v) { return std::pow(v, p); }, [p](T v, T) { return p == T(0) ? T(0) : p * std::pow(v, p - T(1)); }, kX);
}

template <class T>
Var<T> abs(const Var<T>& x) {
  return unary_op(
      "abs", x, [](T v) { return std::abs(v); }, [](T v, T) { return T((v > 0) - (v < 0)); }, kX);
}

template <class T>
Var<T> clamp(const Var<T>& x, double lo, double hi) {
  PNP_CHECK(lo <= hi, "clamp: lo ", lo, " > hi ", hi);
  const T l = T(lo), h = T(hi);
  return unary_op(
      "clamp", x, [l, h](T v) { return std::min(std::max(v, l), h); }, [l, h](T v, T) { return T(v >= l && v <= h); }, kX);
}

template <class T>
Var<T> relu(const Var<T>& x) {
  return unary_op(
      "relu", x, [](T v) { return v > T(0) ? v : T(0); }, [](T, T y) { return T(y > T(0)); }, kY);
}

template <class T>
Var<T> leaky_relu(const Var<T>& x, double negative_slope) {
  const T s = T(negative_slope);
  return unary_op(
      "leaky_relu", x, [s](T v) { return v > T(0) ? v : s * v; }, [s](T v, T) { return v > T(0) ? T(1) : s; }, kX);
}

template <class T>
static T stable_sigmoid(T v) {
  if (v >= T(0)) return T(1) / (T(1) + std::exp(-v));
  const T e = std::exp(v);
  return e / (T(1) + e);
}

template <class T>
Var<T> sigmoid(const Var<T>& x) {
  return unary_op(
      "sigmoid", x, [](T v) { return stable_sigmoid(v); }, [](T, T y) { return y * (T(1) - y); }, kY);
}

template <class T>
Var<T> tanh(const Var<T>& x) {
  return unary_op(
      "tanh", x, [](T v) { return std::tanh(v); }, [](T, T y) { return T(1) - y * y; }, kY);
}

template <class T>
Var<T> softplus(const Var<T>& x, double beta, double threshold) {
  const T b = T(beta), th = T(threshold);
  return unary_op(
      "softplus", x, [b, th](T v) { return b * v > th ? v : std::log1p(std::exp(b * v)) / b; },
      [b, th](T v, T) { return b * v > th ? T(1) : stable_sigmoid(b * v); }, kX);
}

#define PNP_INSTANTIATE_ELEMENTWISE(T)                    \
  template Var<T> add(const Var<T>&, const Var<T>&);      \
  template Var<T> sub(const Var<T>&, const Var<T>&);      \
  template Var<T> mul(const Var<T>&, const Var<T>&);      \
  template Var<T> div(const Var<T>&, const Var<T>&);      \
  template Var<T> neg(const Var<T>&);                     \
  template Var<T> add_scalar(const Var<T>&, double);      \
  template Var<T> mul_scalar(const Var<T>&, double);      \
  template Var<T> rsub_scalar(const Var<T>&, double);     \
  template Var<T> rdiv_scalar(const Var<T>&, double);     \
  template Var<T> exp(const Var<T>&);                     \
  template Var<T> log(const Var<T>&);                     \
  template Var<T> sqrt(const Var<T>&);                    \
  template Var<T> pow(const Var<T>&, double);             \
  template Var<T> abs(const Var<T>&);                     \
  template Var<T> clamp(const Var<T>&, double, double);   \
  template Var<T> relu(const Var<T>&);                    \
  template Var<T> add_n(const std::vector<Var<T>>&);      \
  template Var<T> add_n_relu(const std::vector<Var<T>>&); \
  template Var<T> leaky_relu(const Var<T>&, double);      \
  template Var<T> sigmoid(const Var<T>&);                 \
  template Var<T> tanh(const Var<T>&);                    \
  template Var<T> softplus(const Var<T>&, double, double);
PNP_INSTANTIATE_ELEMENTWISE(float)
PNP_INSTANTIATE_ELEMENTWISE(double)

}  // namespace pnp
