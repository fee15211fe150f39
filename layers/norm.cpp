// Normalization layers; see norm.h.
#include "layers/norm.h"

#include "autograd/error.h"
#include "autograd/ops/channels_last.h"
#include "autograd/ops/nn_ops.h"
#include "autograd/ops/shape_ops.h"

namespace pnp {

template <class T>
BatchNorm2d<T>::BatchNorm2d(const BatchNormOptions& options) : options_(options) {
  const int64_t c = options.channels_;
  if (options.affine_) {
    weight_ = &this->register_parameter("weight", Tensor<T>::ones({c}));
    bias_ = &this->register_parameter("bias", Tensor<T>::zeros({c}));
  }
  running_mean_ = &this->register_buffer("running_mean", Tensor<T>::zeros({c}));
  running_var_ = &this->register_buffer("running_var", Tensor<T>::ones({c}));
  num_batches_tracked_ = &this->register_buffer("num_batches_tracked", Tensor<T>::zeros({}));
}

template <class T>
Var<T> BatchNorm2d<T>::forward(const Var<T>& x) {
  PNP_CHECK((x.dim() == 4 || x.dim() == 2) && x.size(1) == options_.channels_, "BatchNorm2d(", options_.channels_, "): input must be [N, ",
            options_.channels_, ", H, W] or [N, ", options_.channels_, "], got ", shape_str(x.shape()));
  const bool flat = x.dim() == 2;
  const Var<T> x4 = flat ? reshape(x, {x.size(0), x.size(1), 1, 1}) : x;
  Var<T> y = batch_norm2d(x4, weight_ ? *weight_ : Var<T>(), bias_ ? *bias_ : Var<T>(), *running_mean_, *running_var_, this->is_training(),
                          options_.momentum_, options_.eps_);
  if (this->is_training()) (*num_batches_tracked_)[0] += T(1);
  return flat ? reshape(y, x.shape()) : y;
}

template <class T>
GroupNorm<T>::GroupNorm(const GroupNormOptions& options) : options_(options) {
  PNP_CHECK(options.groups_ > 0 && options.channels_ % options.groups_ == 0, "GroupNorm: ", options.channels_,
            " channels do not divide into ", options.groups_, " groups");
  if (options.affine_) {
    weight_ = &this->register_parameter("weight", Tensor<T>::ones({options.channels_}));
    bias_ = &this->register_parameter("bias", Tensor<T>::zeros({options.channels_}));
  }
}

template <class T>
Var<T> GroupNorm<T>::forward(const Var<T>& x) {
  PNP_CHECK(x.dim() >= 2 && x.size(1) == options_.channels_, "GroupNorm(", options_.groups_, ", ", options_.channels_,
            "): input must be [N, ", options_.channels_, ", ...], got ", shape_str(x.shape()));
  return group_norm(x, options_.groups_, weight_ ? *weight_ : Var<T>(), bias_ ? *bias_ : Var<T>(), options_.eps_);
}

template <class T>
Var<T> GroupNorm<T>::forward_nhwc(const Var<T>& x, bool relu) {
  PNP_CHECK(x.dim() == 4 && x.size(3) == options_.channels_, "GroupNorm(", options_.groups_, ", ", options_.channels_,
            "): channels-last input must be [N, H, W, ", options_.channels_, "], got ", shape_str(x.shape()));
  return group_norm_nhwc(x, options_.groups_, weight_ ? *weight_ : Var<T>(), bias_ ? *bias_ : Var<T>(), options_.eps_, relu);
}

template class BatchNorm2d<float>;
template class BatchNorm2d<double>;
template class GroupNorm<float>;
template class GroupNorm<double>;

}  // namespace pnp
