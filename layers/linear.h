// Linear and MLP layers.
//   Linear: y = x W^T + b, weight [out, in], bias [out]; PyTorch's initialisation
//           (kaiming_uniform with a = sqrt(5): U(-1/sqrt(in), 1/sqrt(in)), bias likewise).
//   MLP:    Linear fc0 -> [norm0] -> act -> fc1 -> ... -> fc{L-1} (the last layer is linear:
//           no norm, no activation). Widths [w0, w1, ..., wL] give L layers; x [..., w0].
#pragma once

#include "layers/module.h"

namespace pnp {

struct LinearOptions {
  LinearOptions(int64_t in, int64_t out) : in_(in), out_(out) {}
  LinearOptions& bias(bool b) {
    bias_ = b;
    return *this;
  }
  int64_t in_, out_;
  bool bias_ = true;
};

template <class T>
class Linear : public Layer<T> {
 public:
  explicit Linear(const LinearOptions& options, Rng* rng = nullptr);
  Var<T> forward(const Var<T>& x) override;  // [..., in] -> [..., out]
  Var<T>& weight() { return *weight_; }      // [out, in]
  Var<T>* bias() { return bias_; }           // [out] or null

 private:
  Var<T>* weight_;
  Var<T>* bias_ = nullptr;
};

enum class Activation { None, ReLU, LeakyReLU, Tanh, Sigmoid };
enum class Norm { None, Batch, Group };

struct MLPOptions {
  explicit MLPOptions(std::vector<int64_t> widths) : widths_(std::move(widths)) {}
  MLPOptions& activation(Activation a) {
    activation_ = a;
    return *this;
  }
  MLPOptions& negative_slope(double s) {
    negative_slope_ = s;
    return *this;
  }
  MLPOptions& norm(Norm n) {
    norm_ = n;
    return *this;
  }
  MLPOptions& norm_groups(int64_t g) {
    norm_groups_ = g;
    return *this;
  }
  std::vector<int64_t> widths_;
  Activation activation_ = Activation::ReLU;
  double negative_slope_ = 0.01;
  Norm norm_ = Norm::None;
  int64_t norm_groups_ = 8;
};

template <class T>
Var<T> activate(const Var<T>& x, Activation a, double negative_slope = 0.01);

template <class T>
class MLP : public Layer<T> {
 public:
  explicit MLP(const MLPOptions& options, Rng* rng = nullptr);
  Var<T> forward(const Var<T>& x) override;  // [N, w0] -> [N, wL] (norms need 2-D input)

 private:
  MLPOptions options_;
  std::vector<std::shared_ptr<Linear<T>>> layers_;
  std::vector<std::shared_ptr<Layer<T>>> norms_;
};

}  // namespace pnp
