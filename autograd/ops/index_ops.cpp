// Index and mask ops; semantics in index_ops.h.
#include "autograd/ops/index_ops.h"

#include <cstring>

#include "autograd/error.h"
#include "autograd/ops/elementwise.h"
#include "autograd/profiler.h"

namespace pnp {

namespace {

void check_index(int64_t value, int64_t extent, const char* op, int64_t position) {
  PNP_CHECK(value >= 0 && value < extent, op, ": index ", value, " at position ", position, " is out of range for an axis of extent ",
            extent);
}

// Calls f(flat position in index, offset in x) for every element of an index tensor of x's rank.
template <class F>
void for_each_gather(const Shape& x_shape, int64_t a, const IndexTensor& index, const char* op, F f) {
  const int64_t rank = int64_t(x_shape.size());
  PNP_CHECK(index.dim() == rank, op, ": index has shape ", shape_str(index.shape()), " but the tensor has ", shape_str(x_shape),
            " (ranks must match)");
  for (int64_t d = 0; d < rank; ++d)
    PNP_CHECK(d == a || index.shape()[size_t(d)] <= x_shape[size_t(d)], op, ": index shape ", shape_str(index.shape()),
              " exceeds tensor shape ", shape_str(x_shape), " on axis ", d);
  const Shape xs = row_major_strides(x_shape);
  const int64_t n = index.numel();
  std::vector<int64_t> m(size_t(rank), 0);
  for (int64_t p = 0; p < n; ++p) {
    const int64_t i = index[p];
    check_index(i, x_shape[size_t(a)], op, p);
    int64_t offset = i * xs[size_t(a)];
    for (int64_t d = 0; d < rank; ++d)
      if (d != a) offset += m[size_t(d)] * xs[size_t(d)];
    f(p, offset);
    for (int64_t d = rank - 1; d >= 0; --d) {
      if (++m[size_t(d)] < index.shape()[size_t(d)]) break;
      m[size_t(d)] = 0;
    }
  }
}

}  // namespace

template <class T>
Tensor<T> gather_tensor(const Tensor<T>& x, int64_t axis, const IndexTensor& index) {
  const int64_t a = normalize_axis(axis, x.dim(), "gather");
  Tensor<T> y = Tensor<T>::empty(index.shape());
  for_each_gather(x.shape(), a, index, "gather", [&](int64_t p, int64_t off) { y[p] = x[off]; });
  return y;
}

template <class T>
void scatter_add_into(Tensor<T>& out, int64_t axis, const IndexTensor& index, const Tensor<T>& src) {
  const int64_t a = normalize_axis(axis, out.dim(), "scatter_add");
  check_same_shape(src.shape(), index.shape(), "scatter_add", "src and index");
  for_each_gather(out.shape(), a, index, "scatter_add", [&](int64_t p, int64_t off) { out[off] += src[p]; });
}

template <class T>
Var<T> index_select(const Var<T>& x, int64_t axis, const IndexTensor& index) {
  PNP_PROFILE_OP("index_select");
  PNP_CHECK(index.dim() == 1, "index_select: index must be 1-D, got ", shape_str(index.shape()));
  const int64_t a = normalize_axis(axis, x.dim(), "index_select");
  const int64_t extent = x.shape()[size_t(a)];
  int64_t outer = 1, inner = 1;
  for (int64_t d = 0; d < a; ++d) outer *= x.shape()[size_t(d)];
  for (size_t d = size_t(a) + 1; d < x.shape().size(); ++d) inner *= x.shape()[d];
  const int64_t count = index.numel();
  for (int64_t l = 0; l < count; ++l) check_index(index[l], extent, "index_select", l);
  Shape out_shape = x.shape();
  out_shape[size_t(a)] = count;
  Tensor<T> y = Tensor<T>::empty(out_shape);
  const T* src = x.value().data();
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t l = 0; l < count; ++l)
      std::memcpy(y.data() + (o * count + l) * inner, src + (o * extent + index[l]) * inner, size_t(inner) * sizeof(T));
  Shape in_shape = x.shape();
  return record_op<T>("index_select", std::move(y), {&x},
                      [in_shape, index, outer, inner, count, extent](const Tensor<T>& g, GradSink<T>& sink) {
                        Tensor<T> dx = Tensor<T>::zeros(in_shape);
                        for (int64_t o = 0; o < outer; ++o)
                          for (int64_t l = 0; l < count; ++l) {
                            T* dst = dx.data() + (o * extent + index[l]) * inner;
                            const T* row = g.data() + (o * count + l) * inner;
                            for (int64_t i = 0; i < inner; ++i) dst[i] += row[i];
                          }
                        sink.add(0, std::move(dx));
                      });
}

template <class T>
Var<T> gather(const Var<T>& x, int64_t axis, const IndexTensor& index) {
  PNP_PROFILE_OP("gather");
  Tensor<T> y = gather_tensor(x.value(), axis, index);
  Shape in_shape = x.shape();
  return record_op<T>("gather", std::move(y), {&x}, [in_shape, axis, index](const Tensor<T>& g, GradSink<T>& sink) {
    Tensor<T> dx = Tensor<T>::zeros(in_shape);
    scatter_add_into(dx, axis, index, g);
    sink.add(0, std::move(dx));
  });
}

template <class T>
Var<T> scatter_add(const Var<T>& base, int64_t axis, const IndexTensor& index, const Var<T>& src) {
  PNP_PROFILE_OP("scatter_add");
  Tensor<T> y = base.value().clone();
  scatter_add_into(y, axis, index, src.value());
  return record_op<T>("scatter_add", std::move(y), {&base, &src}, [axis, index](const Tensor<T>& g, GradSink<T>& sink) {
    sink.add(0, g);
    if (sink.needs(1)) sink.add(1, gather_tensor(g, axis, index));
  });
}

template <class T>
Var<T> where(const MaskTensor& mask, const Var<T>& a, const Var<T>& b) {
  PNP_PROFILE_OP("where");
  const Shape out_shape = broadcast_shapes(broadcast_shapes(mask.shape(), a.shape(), "where"), b.shape(), "where");
  const MaskTensor m = expand_tensor(mask, out_shape);
  const Tensor<T> ea = expand_tensor(a.value(), out_shape);
  const Tensor<T> eb = expand_tensor(b.value(), out_shape);
  Tensor<T> y = Tensor<T>::empty(out_shape);
  for (int64_t i = 0; i < y.numel(); ++i) y[i] = m[i] ? ea[i] : eb[i];
  return record_op<T>("where", std::move(y), {&a, &b}, [m](const Tensor<T>& g, GradSink<T>& sink) {
    if (sink.needs(0)) {
      Tensor<T> da = Tensor<T>::empty(g.shape());
      for (int64_t i = 0; i < g.numel(); ++i) da[i] = m[i] ? g[i] : T(0);
      sink.add(0, std::move(da));
    }
    if (sink.needs(1)) {
      Tensor<T> db = Tensor<T>::empty(g.shape());
      for (int64_t i = 0; i < g.numel(); ++i) db[i] = m[i] ? T(0) : g[i];
      sink.add(1, std::move(db));
    }
  });
}

template <class T>
Var<T> masked_fill(const Var<T>& x, const MaskTensor& mask, double value) {
  PNP_CHECK(broadcast_shapes(x.shape(), mask.shape(), "masked_fill") == x.shape(), "masked_fill: mask of shape ", shape_str(mask.shape()),
            " does not broadcast to the tensor's ", shape_str(x.shape()));
  return where(mask, Var<T>(Tensor<T>::full({}, T(value))), x);
}

IndexTensor nonzero(const MaskTensor& mask) {
  std::vector<int64_t> positions;
  for (int64_t i = 0; i < mask.numel(); ++i)
    if (mask[i]) positions.push_back(i);
  return IndexTensor::from_data({int64_t(positions.size())}, positions);
}

#define PNP_INSTANTIATE_INDEX_OPS(T)                                                      \
  template Var<T> index_select(const Var<T>&, int64_t, const IndexTensor&);               \
  template Var<T> gather(const Var<T>&, int64_t, const IndexTensor&);                     \
  template Var<T> scatter_add(const Var<T>&, int64_t, const IndexTensor&, const Var<T>&); \
  template Var<T> where(const MaskTensor&, const Var<T>&, const Var<T>&);                 \
  template Var<T> masked_fill(const Var<T>&, const MaskTensor&, double);                  \
  template Tensor<T> gather_tensor(const Tensor<T>&, int64_t, const IndexTensor&);        \
  template void scatter_add_into(Tensor<T>&, int64_t, const IndexTensor&, const Tensor<T>&);
PNP_INSTANTIATE_INDEX_OPS(float)
PNP_INSTANTIATE_INDEX_OPS(double)

}  // namespace pnp
