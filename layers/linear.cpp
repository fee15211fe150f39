// Linear and MLP; see linear.h.
#include "layers/linear.h"

#include <cmath>

#include "autograd/error.h"
#include "autograd/ops/elementwise.h"
#include "autograd/ops/nn_ops.h"
#include "layers/init.h"
#include "layers/norm.h"

namespace pnp {

template <class T>
Linear<T>::Linear(const LinearOptions& o, Rng* rng) {
  PNP_CHECK(o.in_ > 0 && o.out_ > 0, "Linear: sizes must be positive, got ", o.in_, " -> ", o.out_);
  Rng& r = rng ? *rng : init::default_rng();
  Tensor<T> w = Tensor<T>::empty({o.out_, o.in_});
  init::kaiming_uniform(w, r, o.in_);
  weight_ = &this->register_parameter("weight", std::move(w));
  if (o.bias_) {
    Tensor<T> b = Tensor<T>::empty({o.out_});
    const double bound = 1.0 / std::sqrt(double(o.in_));
    init::uniform(b, r, -bound, bound);
    bias_ = &this->register_parameter("bias", std::move(b));
  }
}

template <class T>
Var<T> Linear<T>::forward(const Var<T>& x) {
  return linear(x, *weight_, bias_ ? *bias_ : Var<T>());
}

template <class T>
Var<T> activate(const Var<T>& x, Activation a, double negative_slope) {
  switch (a) {
    case Activation::None:
      return x;
    case Activation::ReLU:
      return relu(x);
    case Activation::LeakyReLU:
      return leaky_relu(x, negative_slope);
    case Activation::Tanh:
      return tanh(x);
    case Activation::Sigmoid:
      return sigmoid(x);
  }
  return x;
}

template <class T>
MLP<T>::MLP(const MLPOptions& o, Rng* rng) : options_(o) {
  PNP_CHECK(o.widths_.size() >= 2, "MLP: need at least two widths (input and output), got ", o.widths_.size());
  const size_t layers = o.widths_.size() - 1;
  for (size_t i = 0; i < layers; ++i) {
    layers_.push_back(
        this->register_module("fc" + std::to_string(i), std::make_shared<Linear<T>>(LinearOptions(o.widths_[i], o.widths_[i + 1]), rng)));
    if (i + 1 < layers && o.norm_ != Norm::None) {
      std::shared_ptr<Layer<T>> norm;
      if (o.norm_ == Norm::Batch)
        norm = std::make_shared<BatchNorm2d<T>>(BatchNormOptions(o.widths_[i + 1]));
      else
        norm = std::make_shared<GroupNorm<T>>(GroupNormOptions(o.norm_groups_, o.widths_[i + 1]));
      norms_.push_back(this->register_module("norm" + std::to_string(i), norm));
    }
  }
}

template <class T>
Var<T> MLP<T>::forward(const Var<T>& x) {
  Var<T> h = x;
  for (size_t i = 0; i < layers_.size(); ++i) {
    h = layers_[i]->forward(h);
    if (i + 1 < layers_.size()) {
      if (!norms_.empty()) h = norms_[i]->forward(h);
      h = activate(h, options_.activation_, options_.negative_slope_);
    }
  }
  return h;
}

template class Linear<float>;
template class Linear<double>;
template class MLP<float>;
template class MLP<double>;
template Var<float> activate(const Var<float>&, Activation, double);
template Var<double> activate(const Var<double>&, Activation, double);

}  // namespace pnp
