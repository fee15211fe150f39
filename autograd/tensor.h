// Tensor<T>: an N-d, row-major, contiguous array over shared storage from the caching
// allocator. Copies share storage (like a PyTorch tensor); clone() copies the data.
// Instantiated for float and double (values), int64_t (indices) and uint8_t (masks).
//
// A Tensor is plain data: it has no autograd. Var<T> (var.h) wraps one for the tape.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>

#include "autograd/rng.h"
#include "autograd/shape.h"

namespace pnp {

// A block of memory from the caching allocator, returned to it on destruction.
class Storage {
 public:
  explicit Storage(size_t bytes);
  ~Storage();
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;
  void* data() const { return data_; }
  size_t bytes() const { return bytes_; }

 private:
  void* data_;
  size_t bytes_;
};

template <class T>
class Tensor {
 public:
  using Scalar = T;
  using ArrayMap = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>, Eigen::Aligned64>;
  using ConstArrayMap = Eigen::Map<const Eigen::Array<T, Eigen::Dynamic, 1>, Eigen::Aligned64>;
  using MatrixMap = Eigen::Map<Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
  using ConstMatrixMap = Eigen::Map<const Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;

  Tensor() = default;  // undefined: no storage, defined() is false

  // Creation.
  static Tensor empty(const Shape& shape);  // uninitialised (NaN-filled under PoisonGuard)
  static Tensor zeros(const Shape& shape);
  static Tensor ones(const Shape& shape);
  static Tensor full(const Shape& shape, T value);
  static Tensor arange(int64_t n);  // 0, 1, ..., n-1
  static Tensor arange(double start, double end, double step);
  static Tensor from_data(const Shape& shape, const std::vector<T>& values);
  static Tensor from_data(const Shape& shape, std::initializer_list<T> values);
  static Tensor from_data(const Shape& shape, const T* values);
  static Tensor scalar(T value) { return full({}, value); }
  // Seeded fills (float types only).
  static Tensor uniform(const Shape& shape, Rng& rng, double lo = 0.0, double hi = 1.0);
  static Tensor normal(const Shape& shape, Rng& rng, double mean = 0.0, double stddev = 1.0);

  bool defined() const { return storage_ != nullptr; }
  const Shape& shape() const { return shape_; }
  int64_t dim() const { return int64_t(shape_.size()); }
  int64_t size(int64_t axis) const;  // negative axes count from the end
  int64_t numel() const { return numel_; }

  T* data() { return data_; }
  const T* data() const { return data_; }
  T& operator[](int64_t flat_index) { return data_[flat_index]; }
  const T& operator[](int64_t flat_index) const { return data_[flat_index]; }
  T& at(std::initializer_list<int64_t> index);
  const T& at(std::initializer_list<int64_t> index) const;
  T item() const;  // the single element of a one-element tensor

  // A view with another shape over the same storage; one extent may be -1.
  Tensor reshape(const Shape& shape) const;
  Tensor clone() const;
  void fill(T value);
  void copy_from(const Tensor& other);  // same numel; copies the data
  bool shares_storage_with(const Tensor& other) const { return storage_ && storage_ == other.storage_; }
  long storage_use_count() const { return storage_.use_count(); }
  template <class U>
  Tensor<U> cast() const;
  std::vector<T> to_vector() const { return std::vector<T>(data_, data_ + numel_); }
  std::string to_string(int64_t max_elements = 16) const;

  // Eigen views of the data. matrix() maps a [rows, cols] row-major matrix.
  ArrayMap array() { return ArrayMap(data_, numel_); }
  ConstArrayMap array() const { return ConstArrayMap(data_, numel_); }
  MatrixMap matrix(int64_t rows, int64_t cols);
  ConstMatrixMap matrix(int64_t rows, int64_t cols) const;

 private:
  std::shared_ptr<Storage> storage_;
  T* data_ = nullptr;
  Shape shape_;
  int64_t numel_ = 0;
};

using IndexTensor = Tensor<int64_t>;  // integer indices: never a variable
using MaskTensor = Tensor<uint8_t>;   // 0 / 1 masks: never a variable

// Throws "op: shape mismatch, <what> ... vs ..." when the shapes differ.
void check_same_shape(const Shape& a, const Shape& b, const char* op, const char* what = "inputs");

}  // namespace pnp
