// Reductions; formulas in reduce.h. Axis reductions view x as [outer, n, inner].
#include "autograd/ops/reduce.h"

#include "autograd/error.h"
#include "autograd/profiler.h"

namespace pnp {

namespace {

struct AxisView {
  int64_t outer = 1, n = 1, inner = 1;
  Shape out_shape;   // without the axis (or with 1 when keepdim)
  Shape kept_shape;  // with 1 at the axis
};

AxisView axis_view(const Shape& shape, int64_t axis, bool keepdim, const char* op) {
  const int64_t a = normalize_axis(axis, int64_t(shape.size()), op);
  AxisView v;
  for (int64_t i = 0; i < a; ++i) v.outer *= shape[size_t(i)];
  v.n = shape[size_t(a)];
  for (size_t i = size_t(a) + 1; i < shape.size(); ++i) v.inner *= shape[i];
  v.kept_shape = shape;
  v.kept_shape[size_t(a)] = 1;
  v.out_shape = keepdim ? v.kept_shape : shape;
  if (!keepdim) v.out_shape.erase(v.out_shape.begin() + a);
  return v;
}

// g (of the reduced shape) spread over x's shape, scaled.
template <class T>
Tensor<T> spread(const Tensor<T>& g, const Shape& x_shape, const AxisView& v, T scale) {
  Tensor<T> dx = Tensor<T>::empty(x_shape);
  const T* pg = g.data();
  T* pd = dx.data();
  for (int64_t o = 0; o < v.outer; ++o)
    for (int64_t k = 0; k < v.n; ++k)
      for (int64_t i = 0; i < v.inner; ++i) pd[(o * v.n + k) * v.inner + i] = pg[o * v.inner + i] * scale;
  return dx;
}

template <class T>
Var<T> sum_all(const char* op, const Var<T>& x, T scale) {
  PNP_PROFILE_OP(op);
  const T total = x.value().array().sum() * scale;
  Shape shape = x.shape();
  return record_op<T>(op, Tensor<T>::scalar(total), {&x},
                      [shape, scale](const Tensor<T>& g, GradSink<T>& sink) { sink.add(0, Tensor<T>::full(shape, g[0] * scale)); });
}

template <class T>
Var<T> sum_axis(const char* op, const Var<T>& x, int64_t axis, bool keepdim, bool average) {
  PNP_PROFILE_OP(op);
  const AxisView v = axis_view(x.shape(), axis, keepdim, op);
  PNP_CHECK(!average || v.n > 0, op, ": averaging over an empty axis of ", shape_str(x.shape()));
  const T scale = average ? T(1) / T(v.n) : T(1);
  Tensor<T> y = Tensor<T>::zeros(v.out_shape);
  const T* px = x.value().data();
  T* py = y.data();
  for (int64_t o = 0; o < v.outer; ++o)
    for (int64_t k = 0; k < v.n; ++k)
      for (int64_t i = 0; i < v.inner; ++i) py[o * v.inner + i] += px[(o * v.n + k) * v.inner + i];
  if (average) y.array() *= scale;
  Shape shape = x.shape();
  return record_op<T>(op, std::move(y), {&x},
                      [shape, v, scale](const Tensor<T>& g, GradSink<T>& sink) { sink.add(0, spread(g, shape, v, scale)); });
}

template <class T, bool IsMax>
Var<T> extreme_axis(const char* op, const Var<T>& x, int64_t axis, bool keepdim) {
  PNP_PROFILE_OP(op);
  const AxisView v = axis_view(x.shape(), axis, keepdim, op);
  PNP_CHECK(v.n > 0, op, ": reducing an empty axis of ", shape_str(x.shape()));
  Tensor<T> y = Tensor<T>::empty(v.out_shape);
  IndexTensor where = IndexTensor::empty({v.outer * v.inner});
  const T* px = x.value().data();
  for (int64_t o = 0; o < v.outer; ++o)
    for (int64_t i = 0; i < v.inner; ++i) {
      int64_t best = 0;
      T best_value = px[o * v.n * v.inner + i];
      for (int64_t k = 1; k < v.n; ++k) {
        const T value = px[(o * v.n + k) * v.inner + i];
        if (IsMax ? value > best_value : value < best_value) best = k, best_value = value;
      }
      y[o * v.inner + i] = best_value;
      where[o * v.inner + i] = best;
    }
  Shape shape = x.shape();
  return record_op<T>(op, std::move(y), {&x}, [shape, v, where](const Tensor<T>& g, GradSink<T>& sink) {
    Tensor<T> dx = Tensor<T>::zeros(shape);
    for (int64_t o = 0; o < v.outer; ++o)
      for (int64_t i = 0; i < v.inner; ++i) dx[(o * v.n + where[o * v.inner + i]) * v.inner + i] = g[o * v.inner + i];
    sink.add(0, std::move(dx));
  });
}

template <class T, bool IsMax>
Var<T> extreme_all(const char* op, const Var<T>& x) {
  PNP_PROFILE_OP(op);
  PNP_CHECK(x.numel() > 0, op, ": reducing an empty tensor");
  const Tensor<T>& xv = x.value();
  int64_t best = 0;
  for (int64_t i = 1; i < xv.numel(); ++i)
    if (IsMax ? xv[i] > xv[best] : xv[i] < xv[best]) best = i;
  Shape shape = x.shape();
  return record_op<T>(op, Tensor<T>::scalar(xv[best]), {&x}, [shape, best](const Tensor<T>& g, GradSink<T>& sink) {
    Tensor<T> dx = Tensor<T>::zeros(shape);
    dx[best] = g[0];
    sink.add(0, std::move(dx));
  });
}

}  // namespace

template <class T>
Var<T> sum(const Var<T>& x) {
  return sum_all<T>("sum", x, T(1));
}
template <class T>
Var<T> sum(const Var<T>& x, int64_t axis, bool keepdim) {
  return sum_axis<T>("sum", x, axis, keepdim, false);
}
template <class T>
Var<T> mean(const Var<T>& x) {
  PNP_CHECK(x.numel() > 0, "mean: empty tensor");
  return sum_all<T>("mean", x, T(1) / T(x.numel()));
}
template <class T>
Var<T> mean(const Var<T>& x, int64_t axis, bool keepdim) {
  return sum_axis<T>("mean", x, axis, keepdim, true);
}
template <class T>
Var<T> max(const Var<T>& x) {
  return extreme_all<T, true>("max", x);
}
template <class T>
Var<T> max(const Var<T>& x, int64_t axis, bool keepdim) {
  return extreme_axis<T, true>("max", x, axis, keepdim);
}
template <class T>
Var<T> min(const Var<T>& x) {
  return extreme_all<T, false>("min", x);
}
template <class T>
Var<T> min(const Var<T>& x, int64_t axis, bool keepdim) {
  return extreme_axis<T, false>("min", x, axis, keepdim);
}

template <class T>
IndexTensor argmax(const Tensor<T>& x, int64_t axis) {
  const AxisView v = axis_view(x.shape(), axis, false, "argmax");
  IndexTensor out = IndexTensor::empty(v.out_shape);
  const T* px = x.data();
  for (int64_t o = 0; o < v.outer; ++o)
    for (int64_t i = 0; i < v.inner; ++i) {
      int64_t best = 0;
      for (int64_t k = 1; k < v.n; ++k)
        if (px[(o * v.n + k) * v.inner + i] > px[(o * v.n + best) * v.inner + i]) best = k;
      out[o * v.inner + i] = best;
    }
  return out;
}

#define PNP_INSTANTIATE_REDUCE(T)                     \
  template Var<T> sum(const Var<T>&);                 \
  template Var<T> sum(const Var<T>&, int64_t, bool);  \
  template Var<T> mean(const Var<T>&);                \
  template Var<T> mean(const Var<T>&, int64_t, bool); \
  template Var<T> max(const Var<T>&);                 \
  template Var<T> max(const Var<T>&, int64_t, bool);  \
  template Var<T> min(const Var<T>&);                 \
  template Var<T> min(const Var<T>&, int64_t, bool);  \
  template IndexTensor argmax(const Tensor<T>&, int64_t);
PNP_INSTANTIATE_REDUCE(float)
PNP_INSTANTIATE_REDUCE(double)

}  // namespace pnp
