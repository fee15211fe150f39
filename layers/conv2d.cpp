// Conv2d layer; see conv2d.h.
#include "layers/conv2d.h"

#include <cmath>

#include "autograd/error.h"
#include "layers/init.h"

namespace pnp {

template <class T>
Conv2d<T>::Conv2d(const Conv2dLayerOptions& o, Rng* rng) : options_(o) {
  const int64_t g = o.conv_.groups;
  PNP_CHECK(o.in_ > 0 && o.out_ > 0 && o.kernel_ > 0 && o.in_ % g == 0 && o.out_ % g == 0, "Conv2d: in ", o.in_, ", out ", o.out_,
            ", kernel ", o.kernel_, ", groups ", g, " (sizes positive, channels divisible by groups)");
  Rng& r = rng ? *rng : init::default_rng();
  const int64_t fan_in = o.in_ / g * o.kernel_ * o.kernel_;
  Tensor<T> w = Tensor<T>::empty({o.out_, o.in_ / g, o.kernel_, o.kernel_});
  init::kaiming_uniform(w, r, fan_in);
  weight_ = &this->register_parameter("weight", std::move(w));
  if (o.bias_) {
    Tensor<T> b = Tensor<T>::empty({o.out_});
    const double bound = 1.0 / std::sqrt(double(fan_in));
    init::uniform(b, r, -bound, bound);
    bias_ = &this->register_parameter("bias", std::move(b));
  }
}

template <class T>
Var<T> Conv2d<T>::forward(const Var<T>& x) {
  return conv2d(x, *weight_, bias_ ? *bias_ : Var<T>(), options_.conv_);
}

template <class T>
Var<T> Conv2d<T>::forward_nhwc(const Var<T>& x) {
  return conv2d_nhwc(x, *weight_, bias_ ? *bias_ : Var<T>(), options_.conv_);
}

template class Conv2d<float>;
template class Conv2d<double>;

}  // namespace pnp
