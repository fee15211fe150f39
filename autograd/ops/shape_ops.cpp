// Shape ops; semantics in shape_ops.h.
#include "autograd/ops/shape_ops.h"

#include <cstring>

#include "autograd/error.h"
#include "autograd/profiler.h"

namespace pnp {

template <class T>
Var<T> reshape(const Var<T>& x, const Shape& shape) {
  PNP_PROFILE_OP("reshape");
  Shape in_shape = x.shape();
  return record_op<T>("reshape", x.value().reshape(shape), {&x},
                      [in_shape](const Tensor<T>& g, GradSink<T>& sink) { sink.add(0, g.reshape(in_shape)); });
}

template <class T>
Var<T> unsqueeze(const Var<T>& x, int64_t axis) {
  const int64_t a = normalize_axis(axis, x.dim() + 1, "unsqueeze");
  Shape shape = x.shape();
  shape.insert(shape.begin() + a, 1);
  return reshape(x, shape);
}

template <class T>
Var<T> squeeze(const Var<T>& x, int64_t axis) {
  const int64_t a = normalize_axis(axis, x.dim(), "squeeze");
  PNP_CHECK(x.shape()[size_t(a)] == 1, "squeeze: axis ", axis, " of ", shape_str(x.shape()), " is not 1");
  Shape shape = x.shape();
  shape.erase(shape.begin() + a);
  return reshape(x, shape);
}

template <class T>
Tensor<T> permute_tensor(const Tensor<T>& x, const std::vector<int64_t>& dims) {
  const int64_t rank = x.dim();
  PNP_CHECK(int64_t(dims.size()) == rank, "permute: ", dims.size(), " dims for a tensor of shape ", shape_str(x.shape()));
  std::vector<bool> seen(static_cast<size_t>(rank), false);
  Shape out_shape(static_cast<size_t>(rank));
  for (int64_t i = 0; i < rank; ++i) {
    const int64_t d = normalize_axis(dims[size_t(i)], rank, "permute");
    PNP_CHECK(!seen[size_t(d)], "permute: axis ", d, " appears twice");
    seen[size_t(d)] = true;
    out_shape[size_t(i)] = x.shape()[size_t(d)];
  }
  const Shape in_strides = row_major_strides(x.shape());
  std::vector<int64_t> strides(static_cast<size_t>(rank));  // input stride for each output axis
  for (int64_t i = 0; i < rank; ++i) strides[size_t(i)] = in_strides[size_t(normalize_axis(dims[size_t(i)], rank, "permute"))];
  Tensor<T> out = Tensor<T>::empty(out_shape);
  const int64_t n = out.numel();
  if (n == 0) return out;
  if (rank == 0) {
    out[0] = x[0];
    return out;
  }
  const T* src = x.data();
  T* dst = out.data();
  const int64_t inner = out_shape.back(), inner_stride = strides.back();
  std::vector<int64_t> index(size_t(rank - 1), 0);
  for (int64_t r = 0; r < n / inner; ++r) {
    int64_t base = 0;
    for (int64_t d = 0; d < rank - 1; ++d) base += index[size_t(d)] * strides[size_t(d)];
    T* row = dst + r * inner;
    for (int64_t j = 0; j < inner; ++j) row[j] = src[base + j * inner_stride];
    for (int64_t d = rank - 2; d >= 0; --d) {
      if (++index[size_t(d)] < out_shape[size_t(d)]) break;
      index[size_t(d)] = 0;
    }
  }
  return out;
}

template <class T>
Var<T> permute(const Var<T>& x, const std::vector<int64_t>& dims) {
  PNP_PROFILE_OP("permute");
  Tensor<T> y = permute_tensor(x.value(), dims);
  std::vector<int64_t> inverse(dims.size());
  for (size_t i = 0; i < dims.size(); ++i) inverse[size_t(normalize_axis(dims[i], x.dim(), "permute"))] = int64_t(i);
  return record_op<T>("permute", std::move(y), {&x},
                      [inverse](const Tensor<T>& g, GradSink<T>& sink) { sink.add(0, permute_tensor(g, inverse)); });
}

template <class T>
Var<T> transpose(const Var<T>& x, int64_t axis_a, int64_t axis_b) {
  std::vector<int64_t> dims(size_t(x.dim()));
  for (size_t i = 0; i < dims.size(); ++i) dims[i] = int64_t(i);
  std::swap(dims[size_t(normalize_axis(axis_a, x.dim(), "transpose"))], dims[size_t(normalize_axis(axis_b, x.dim(), "transpose"))]);
  return permute(x, dims);
}

// Views each tensor as [outer, extent_k * inner] and copies the slabs side by side.
template <class T>
static Var<T> join(const char* op, const std::vector<Var<T>>& xs, int64_t axis, bool new_axis) {
  PNP_PROFILE_OP(op);
  PNP_CHECK(!xs.empty(), op, ": no inputs");
  const Shape& first = xs[0].shape();
  const int64_t rank = int64_t(first.size());
  const int64_t a = normalize_axis(axis, new_axis ? rank + 1 : rank, op);
  Shape out_shape = first;
  if (new_axis) out_shape.insert(out_shape.begin() + a, 0);
  out_shape[size_t(a)] = 0;
  std::vector<int64_t> extents;
  for (size_t k = 0; k < xs.size(); ++k) {
    Shape s = xs[k].shape();
    if (new_axis) {
      check_same_shape(s, first, op, "stacked tensors");
      s.insert(s.begin() + a, 1);
    } else {
      PNP_CHECK(int64_t(s.size()) == rank, op, ": input ", k, " has shape ", shape_str(s), ", input 0 has ", shape_str(first));
      for (int64_t d = 0; d < rank; ++d)
        PNP_CHECK(d == a || s[size_t(d)] == first[size_t(d)], op, ": input ", k, " has shape ", shape_str(s),
                  ", which differs from input 0's ", shape_str(first), " off the concat axis ", a);
    }
    extents.push_back(s[size_t(a)]);
    out_shape[size_t(a)] += s[size_t(a)];
  }
  int64_t outer = 1, inner = 1;
  for (int64_t d = 0; d < a; ++d) outer *= out_shape[size_t(d)];
  for (size_t d = size_t(a) + 1; d < out_shape.size(); ++d) inner *= out_shape[d];
  Tensor<T> y = Tensor<T>::empty(out_shape);
  const int64_t out_row = out_shape[size_t(a)] * inner;
  int64_t offset = 0;
  for (size_t k = 0; k < xs.size(); ++k) {
    const int64_t row = extents[k] * inner;
    const T* src = xs[k].value().data();
    for (int64_t o = 0; o < outer; ++o) std::memcpy(y.data() + o * out_row + offset, src + o * row, size_t(row) * sizeof(T));
    offset += row;
  }
  std::vector<Shape> shapes;
  for (const Var<T>& x : xs) shapes.push_back(x.shape());
  return record_op<T>(op, std::move(y), xs, [shapes, extents, outer, inner, out_row](const Tensor<T>& g, GradSink<T>& sink) {
    int64_t off = 0;
    for (size_t k = 0; k < shapes.size(); ++k) {
      const int64_t row = extents[k] * inner;
      if (sink.needs(k)) {
        Tensor<T> dx = Tensor<T>::empty(shapes[k]);
        for (int64_t o = 0; o < outer; ++o) std::memcpy(dx.data() + o * row, g.data() + o * out_row + off, size_t(row) * sizeof(T));
        sink.add(k, std::move(dx));
      }
      off += row;
    }
  });
}

template <class T>
Var<T> concat(const std::vector<Var<T>>& xs, int64_t axis) {
  return join("concat", xs, axis, false);
}

template <class T>
Var<T> stack(const std::vector<Var<T>>& xs, int64_t axis) {
  return join("stack", xs, axis, true);
}

template <class T>
Var<T> slice(const Var<T>& x, int64_t axis, int64_t start, int64_t end, int64_t step) {
  PNP_PROFILE_OP("slice");
  const int64_t a = normalize_axis(axis, x.dim(), "slice");
  const int64_t extent = x.shape()[size_t(a)];
  PNP_CHECK(step > 0, "slice: step must be positive, got ", step);
  if (start < 0) start += extent;
  if (end < 0) end += extent;
  start = std::clamp<int64_t>(start, 0, extent);
  end = std::clamp<int64_t>(end, start, extent);
  const int64_t count = (end - start + step - 1) / step;
  Shape out_shape = x.shape();
  out_shape[size_t(a)] = count;
  int64_t outer = 1, inner = 1;
  for (int64_t d = 0; d < a; ++d) outer *= out_shape[size_t(d)];
  for (size_t d = size_t(a) + 1; d < out_shape.size(); ++d) inner *= out_shape[d];
  Tensor<T> y = Tensor<T>::empty(out_shape);
  const T* src = x.value().data();
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t k = 0; k < count; ++k)
      std::memcpy(y.data() + (o * count + k) * inner, src + (o * extent + start + k * step) * inner, size_t(inner) * sizeof(T));
  Shape in_shape = x.shape();
  return record_op<T>(
      "slice", std::move(y), {&x}, [in_shape, outer, inner, count, extent, start, step](const Tensor<T>& g, GradSink<T>& sink) {
        Tensor<T> dx = Tensor<T>::zeros(in_shape);
        for (int64_t o = 0; o < outer; ++o)
          for (int64_t k = 0; k < count; ++k)
            std::memcpy(dx.data() + (o * extent + start + k * step) * inner, g.data() + (o * count + k) * inner, size_t(inner) * sizeof(T));
        sink.add(0, std::move(dx));
      });
}

template <class T>
std::vector<Var<T>> unstack(const Var<T>& x, int64_t axis) {
  PNP_PROFILE_OP("unstack");
  const int64_t a = normalize_axis(axis, x.dim(), "unstack");
  const int64_t count = x.shape()[size_t(a)];
  int64_t outer = 1, inner = 1;
  for (int64_t d = 0; d < a; ++d) outer *= x.shape()[size_t(d)];
  for (size_t d = size_t(a) + 1; d < x.shape().size(); ++d) inner *= x.shape()[d];
  Shape part = x.shape();
  part.erase(part.begin() + a);
  std::vector<Tensor<T>> parts;
  const T* src = x.value().data();
  for (int64_t k = 0; k < count; ++k) {
    Tensor<T> p = Tensor<T>::empty(part);
    for (int64_t o = 0; o < outer; ++o) std::memcpy(p.data() + o * inner, src + (o * count + k) * inner, size_t(inner) * sizeof(T));
    parts.push_back(std::move(p));
  }
  Shape in_shape = x.shape();
  return record_multi_op<T>("unstack", std::move(parts), {x},
                            [in_shape, outer, inner, count](const std::vector<Tensor<T>>& g, GradSink<T>& sink) {
                              Tensor<T> dx = Tensor<T>::empty(in_shape);
                              for (int64_t k = 0; k < count; ++k)
                                for (int64_t o = 0; o < outer; ++o) {
                                  T* dst = dx.data() + (o * count + k) * inner;
                                  if (g[size_t(k)].defined())
                                    std::memcpy(dst, g[size_t(k)].data() + o * inner, size_t(inner) * sizeof(T));
                                  else
                                    std::memset(static_cast<void*>(dst), 0, size_t(inner) * sizeof(T));
                                }
                              sink.add(0, std::move(dx));
                            });
}

#define PNP_INSTANTIATE_SHAPE_OPS(T)                                        \
  template Var<T> reshape(const Var<T>&, const Shape&);                     \
  template Var<T> unsqueeze(const Var<T>&, int64_t);                        \
  template Var<T> squeeze(const Var<T>&, int64_t);                          \
  template Var<T> permute(const Var<T>&, const std::vector<int64_t>&);      \
  template Var<T> transpose(const Var<T>&, int64_t, int64_t);               \
  template Var<T> concat(const std::vector<Var<T>>&, int64_t);              \
  template Var<T> stack(const std::vector<Var<T>>&, int64_t);               \
  template Var<T> slice(const Var<T>&, int64_t, int64_t, int64_t, int64_t); \
  template std::vector<Var<T>> unstack(const Var<T>&, int64_t);             \
  template Tensor<T> permute_tensor(const Tensor<T>&, const std::vector<int64_t>&);
PNP_INSTANTIATE_SHAPE_OPS(float)
PNP_INSTANTIATE_SHAPE_OPS(double)
template Tensor<int64_t> permute_tensor(const Tensor<int64_t>&, const std::vector<int64_t>&);

}  // namespace pnp
