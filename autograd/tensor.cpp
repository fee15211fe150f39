// Tensor implementation; see tensor.h.
#include "autograd/tensor.h"

#include <algorithm>
#include <cstring>
#include <sstream>
#include <type_traits>

#include "autograd/allocator.h"
#include "autograd/error.h"

namespace pnp {

Storage::Storage(size_t bytes) : data_(CachingAllocator::instance().allocate(bytes)), bytes_(bytes) {}
Storage::~Storage() { CachingAllocator::instance().deallocate(data_, bytes_); }

void check_same_shape(const Shape& a, const Shape& b, const char* op, const char* what) {
  PNP_CHECK(a == b, op, ": shape mismatch between ", what, ": ", shape_str(a), " vs ", shape_str(b));
}

template <class T>
Tensor<T> Tensor<T>::empty(const Shape& shape) {
  for (int64_t extent : shape) PNP_CHECK(extent >= 0, "Tensor: negative extent in shape ", shape_str(shape));
  Tensor t;
  t.shape_ = shape;
  t.numel_ = shape_numel(shape);
  t.storage_ = std::make_shared<Storage>(std::max<int64_t>(t.numel_, 1) * sizeof(T));
  t.data_ = static_cast<T*>(t.storage_->data());
  return t;
}

template <class T>
Tensor<T> Tensor<T>::zeros(const Shape& shape) {
  Tensor t = empty(shape);
  std::memset(static_cast<void*>(t.data_), 0, size_t(t.numel_) * sizeof(T));
  return t;
}

template <class T>
Tensor<T> Tensor<T>::ones(const Shape& shape) {
  return full(shape, T(1));
}

template <class T>
Tensor<T> Tensor<T>::full(const Shape& shape, T value) {
  Tensor t = empty(shape);
  t.fill(value);
  return t;
}

template <class T>
Tensor<T> Tensor<T>::arange(int64_t n) {
  Tensor t = empty({n});
  for (int64_t i = 0; i < n; ++i) t.data_[i] = T(i);
  return t;
}

template <class T>
Tensor<T> Tensor<T>::arange(double start, double end, double step) {
  PNP_CHECK(step != 0.0, "Tensor::arange: step must be non-zero");
  const int64_t n = std::max<int64_t>(0, int64_t(std::ceil((end - start) / step)));
  Tensor t = empty({n});
  for (int64_t i = 0; i < n; ++i) t.data_[i] = T(start + double(i) * step);
  return t;
}

template <class T>
Tensor<T> Tensor<T>::from_data(const Shape& shape, const T* values) {
  Tensor t = empty(shape);
  if (t.numel_) std::memcpy(static_cast<void*>(t.data_), values, size_t(t.numel_) * sizeof(T));
  return t;
}

template <class T>
Tensor<T> Tensor<T>::from_data(const Shape& shape, const std::vector<T>& values) {
  PNP_CHECK(int64_t(values.size()) == shape_numel(shape), "Tensor::from_data: ", values.size(), " values for shape ", shape_str(shape),
            " (", shape_numel(shape), " elements)");
  return from_data(shape, values.data());
}

template <class T>
Tensor<T> Tensor<T>::from_data(const Shape& shape, std::initializer_list<T> values) {
  return from_data(shape, std::vector<T>(values));
}

template <class T>
Tensor<T> Tensor<T>::uniform(const Shape& shape, Rng& rng, double lo, double hi) {
  Tensor t = empty(shape);
  if constexpr (std::is_floating_point_v<T>) {
    for (int64_t i = 0; i < t.numel_; ++i) t.data_[i] = T(rng.uniform(lo, hi));
  } else {
    throw Error("Tensor::uniform: only for float and double tensors");
  }
  return t;
}

template <class T>
Tensor<T> Tensor<T>::normal(const Shape& shape, Rng& rng, double mean, double stddev) {
  Tensor t = empty(shape);
  if constexpr (std::is_floating_point_v<T>) {
    for (int64_t i = 0; i < t.numel_; ++i) t.data_[i] = T(rng.normal(mean, stddev));
  } else {
    throw Error("Tensor::normal: only for float and double tensors");
  }
  return t;
}

template <class T>
int64_t Tensor<T>::size(int64_t axis) const {
  return shape_[size_t(normalize_axis(axis, dim(), "Tensor::size"))];
}

template <class T>
T& Tensor<T>::at(std::initializer_list<int64_t> index) {
  return const_cast<T&>(static_cast<const Tensor&>(*this).at(index));
}

template <class T>
const T& Tensor<T>::at(std::initializer_list<int64_t> index) const {
  PNP_CHECK(int64_t(index.size()) == dim(), "Tensor::at: ", index.size(), " indices for a tensor of shape ", shape_str(shape_));
  int64_t flat = 0;
  size_t axis = 0;
  for (int64_t i : index) {
    PNP_CHECK(i >= 0 && i < shape_[axis], "Tensor::at: index ", i, " out of range on axis ", axis, " of shape ", shape_str(shape_));
    flat = flat * shape_[axis] + i;
    ++axis;
  }
  return data_[flat];
}

template <class T>
T Tensor<T>::item() const {
  PNP_CHECK(numel_ == 1, "Tensor::item: tensor of shape ", shape_str(shape_), " has ", numel_, " elements, not 1");
  return data_[0];
}

template <class T>
Tensor<T> Tensor<T>::reshape(const Shape& shape) const {
  Shape resolved = shape;
  int64_t known = 1, infer = -1;
  for (size_t i = 0; i < resolved.size(); ++i) {
    if (resolved[i] == -1) {
      PNP_CHECK(infer < 0, "reshape: more than one -1 in ", shape_str(shape));
      infer = int64_t(i);
    } else {
      known *= resolved[i];
    }
  }
  if (infer >= 0) {
    PNP_CHECK(known > 0 && numel_ % known == 0, "reshape: cannot infer -1 in ", shape_str(shape), " for ", numel_, " elements");
    resolved[size_t(infer)] = numel_ / known;
  }
  PNP_CHECK(shape_numel(resolved) == numel_, "reshape: shape ", shape_str(shape_), " (", numel_, " elements) cannot become ",
            shape_str(shape));
  Tensor t = *this;
  t.shape_ = resolved;
  return t;
}

template <class T>
Tensor<T> Tensor<T>::clone() const {
  if (!defined()) return Tensor();
  return from_data(shape_, data_);
}

template <class T>
void Tensor<T>::fill(T value) {
  std::fill(data_, data_ + numel_, value);
}

template <class T>
void Tensor<T>::copy_from(const Tensor& other) {
  PNP_CHECK(other.numel_ == numel_, "Tensor::copy_from: ", shape_str(other.shape_), " into ", shape_str(shape_));
  if (numel_) std::memmove(static_cast<void*>(data_), other.data_, size_t(numel_) * sizeof(T));
}

template <class T>
template <class U>
Tensor<U> Tensor<T>::cast() const {
  Tensor<U> out = Tensor<U>::empty(shape_);
  for (int64_t i = 0; i < numel_; ++i) out[i] = U(data_[i]);
  return out;
}

template <class T>
std::string Tensor<T>::to_string(int64_t max_elements) const {
  std::ostringstream out;
  out << "Tensor" << shape_str(shape_) << " {";
  for (int64_t i = 0; i < std::min(numel_, max_elements); ++i) out << (i ? ", " : "") << +data_[i];
  if (numel_ > max_elements) out << ", ...";
  out << '}';
  return out.str();
}

template <class T>
typename Tensor<T>::MatrixMap Tensor<T>::matrix(int64_t rows, int64_t cols) {
  PNP_CHECK(rows * cols == numel_, "Tensor::matrix: [", rows, ", ", cols, "] over ", shape_str(shape_));
  return MatrixMap(data_, rows, cols);
}

template <class T>
typename Tensor<T>::ConstMatrixMap Tensor<T>::matrix(int64_t rows, int64_t cols) const {
  PNP_CHECK(rows * cols == numel_, "Tensor::matrix: [", rows, ", ", cols, "] over ", shape_str(shape_));
  return ConstMatrixMap(data_, rows, cols);
}

template class Tensor<float>;
template class Tensor<double>;
template class Tensor<int64_t>;
template class Tensor<uint8_t>;

#define PNP_INSTANTIATE_CAST(FROM, TO) template Tensor<TO> Tensor<FROM>::cast<TO>() const;
#define PNP_INSTANTIATE_CASTS_FROM(FROM) \
  PNP_INSTANTIATE_CAST(FROM, float)      \
  PNP_INSTANTIATE_CAST(FROM, double)     \
  PNP_INSTANTIATE_CAST(FROM, int64_t)    \
  PNP_INSTANTIATE_CAST(FROM, uint8_t)
PNP_INSTANTIATE_CASTS_FROM(float)
PNP_INSTANTIATE_CASTS_FROM(double)
PNP_INSTANTIATE_CASTS_FROM(int64_t)
PNP_INSTANTIATE_CASTS_FROM(uint8_t)

}  // namespace pnp
