// Conv2d layer: weight [out, in / groups, k, k], bias [out]; PyTorch's initialisation
// (kaiming_uniform with a = sqrt(5) over fan_in = in / groups * k * k; bias U(+-1/sqrt(fan_in))).
#pragma once

#include "autograd/ops/conv.h"
#include "layers/module.h"

namespace pnp {

struct Conv2dLayerOptions {
  Conv2dLayerOptions(int64_t in, int64_t out, int64_t kernel) : in_(in), out_(out), kernel_(kernel) {}
  Conv2dLayerOptions& stride(int64_t s) {
    conv_.set_stride(s);
    return *this;
  }
  Conv2dLayerOptions& padding(int64_t p) {
    conv_.set_padding(p);
    return *this;
  }
  Conv2dLayerOptions& dilation(int64_t d) {
    conv_.set_dilation(d);
    return *this;
  }
  Conv2dLayerOptions& groups(int64_t g) {
    conv_.set_groups(g);
    return *this;
  }
  Conv2dLayerOptions& bias(bool b) {
    bias_ = b;
    return *this;
  }
  int64_t in_, out_, kernel_;
  Conv2dOptions conv_;
  bool bias_ = true;
};

template <class T>
class Conv2d : public Layer<T> {
 public:
  explicit Conv2d(const Conv2dLayerOptions& options, Rng* rng = nullptr);
  Var<T> forward(const Var<T>& x) override;  // [N, in, H, W] -> [N, out, HO, WO]
  Var<T> forward_nhwc(const Var<T>& x);      // [N, H, W, in] -> [N, HO, WO, out] (groups 1)

 private:
  Conv2dLayerOptions options_;
  Var<T>* weight_;
  Var<T>* bias_ = nullptr;
};

}  // namespace pnp
