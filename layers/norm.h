// Normalization layers (PyTorch semantics and state_dict keys).
//   BatchNorm2d: weight [C] (1), bias [C] (0), buffers running_mean [C] (0), running_var [C] (1),
//     num_batches_tracked []; train(): batch statistics and running-statistics update;
//     eval(): running statistics. Also accepts [N, C] input (as BatchNorm1d does).
//   GroupNorm: weight [C] (1), bias [C] (0); the same in train and eval.
#pragma once

#include "layers/module.h"

namespace pnp {

struct BatchNormOptions {
  explicit BatchNormOptions(int64_t channels) : channels_(channels) {}
  BatchNormOptions& eps(double e) {
    eps_ = e;
    return *this;
  }
  BatchNormOptions& momentum(double m) {
    momentum_ = m;
    return *this;
  }
  BatchNormOptions& affine(bool a) {
    affine_ = a;
    return *this;
  }
  int64_t channels_;
  double eps_ = 1e-5, momentum_ = 0.1;
  bool affine_ = true;
};

template <class T>
class BatchNorm2d : public Layer<T> {
 public:
  explicit BatchNorm2d(const BatchNormOptions& options);
  Var<T> forward(const Var<T>& x) override;  // [N, C, H, W] or [N, C]
  Tensor<T>& running_mean() { return *running_mean_; }
  Tensor<T>& running_var() { return *running_var_; }

 private:
  BatchNormOptions options_;
  Var<T>* weight_ = nullptr;
  Var<T>* bias_ = nullptr;
  Tensor<T>* running_mean_;
  Tensor<T>* running_var_;
  Tensor<T>* num_batches_tracked_;
};

struct GroupNormOptions {
  GroupNormOptions(int64_t groups, int64_t channels) : groups_(groups), channels_(channels) {}
  GroupNormOptions& eps(double e) {
    eps_ = e;
    return *this;
  }
  GroupNormOptions& affine(bool a) {
    affine_ = a;
    return *this;
  }
  int64_t groups_, channels_;
  double eps_ = 1e-5;
  bool affine_ = true;
};

template <class T>
class GroupNorm : public Layer<T> {
 public:
  explicit GroupNorm(const GroupNormOptions& options);
  Var<T> forward(const Var<T>& x) override;                 // [N, C, ...]
  Var<T> forward_nhwc(const Var<T>& x, bool relu = false);  // [N, H, W, C]; relu: relu(norm(x)) in one op

 private:
  GroupNormOptions options_;
  Var<T>* weight_ = nullptr;
  Var<T>* bias_ = nullptr;
};

}  // namespace pnp
