// Optimizers, gradient clipping and the learning-rate schedule. Updates follow PyTorch 1.13
// (torch.optim, foreach=False) exactly, so trajectories match it step for step:
//   SGD:  g += wd p; buf = g (first step) or momentum buf + (1 - dampening) g;
//         d = nesterov ? g + momentum buf : buf (or g without momentum); p -= lr d
//   Adam: g += wd p (L2, not decoupled); m = b1 m + (1 - b1) g; v = b2 v + (1 - b2) g^2;
//         p -= lr / (1 - b1^t) m / (sqrt(v) / sqrt(1 - b2^t) + eps)
// Parameters without a gradient are skipped (their state does not advance). The optimizer
// keeps its per-parameter state under the parameters' dotted names, for checkpoints. A module's
// parameters may take a fraction of the rate (set_lr_scale: PyTorch's parameter groups with
// their own lr); the update then uses lr times that fraction.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "layers/module.h"

namespace pnp {

template <class T>
class Optimizer {
 public:
  using NamedParams = std::vector<std::pair<std::string, Var<T>*>>;
  Optimizer(NamedParams params, double lr);
  virtual ~Optimizer() = default;
  virtual void step() = 0;
  virtual const char* type() const = 0;
  void zero_grad();
  double lr() const { return lr_; }
  void set_lr(double lr) { lr_ = lr; }
  // Parameters named `module` or under it ("backbone" takes "backbone.stem1.weight") are updated
  // with lr() * scale from the next step on (1 restores the common rate). Returns how many.
  size_t set_lr_scale(const std::string& module, double scale);
  double lr_of(size_t i) const { return lr_ * lr_scale_[i]; }  // parameter i's rate this step
  int64_t step_count() const { return steps_; }
  void set_step_count(int64_t steps) { steps_ = steps; }
  const NamedParams& params() const { return params_; }
  // The state tensors as (kind/parameter name, tensor), e.g. "exp_avg/fc0.weight".
  std::vector<std::pair<std::string, Tensor<T>*>> named_state();
  // Restores one state tensor (from a checkpoint). Throws unless the parameter exists and the
  // shape fits the kind ("step" is a scalar, every other kind has the parameter's shape).
  void load_state(const std::string& key, Tensor<T> value);
  // Why load_state would refuse this entry ("" when it would accept it).
  std::string check_state(const std::string& key, const Shape& shape) const;

 protected:
  // The state tensor `kind` of parameter i, created as zeros of `shape` (default: the
  // parameter's) on first use.
  Tensor<T>& state(const std::string& kind, size_t i, const Shape* shape = nullptr);
  bool has_state(const std::string& kind, size_t i) const;
  NamedParams params_;
  double lr_;
  std::vector<double> lr_scale_;  // one a parameter, 1 unless set_lr_scale changed it
  int64_t steps_ = 0;
  std::map<std::string, Tensor<T>> state_;  // key: kind + "/" + parameter name
};

struct SGDOptions {
  explicit SGDOptions(double lr) : lr_(lr) {}
  SGDOptions& momentum(double m) {
    momentum_ = m;
    return *this;
  }
  SGDOptions& dampening(double d) {
    dampening_ = d;
    return *this;
  }
  SGDOptions& weight_decay(double w) {
    weight_decay_ = w;
    return *this;
  }
  SGDOptions& nesterov(bool n) {
    nesterov_ = n;
    return *this;
  }
  double lr_, momentum_ = 0, dampening_ = 0, weight_decay_ = 0;
  bool nesterov_ = false;
};

template <class T>
class SGD : public Optimizer<T> {
 public:
  SGD(typename Optimizer<T>::NamedParams params, const SGDOptions& options);
  void step() override;
  const char* type() const override { return "sgd"; }

 private:
  SGDOptions options_;
};

struct AdamOptions {
  explicit AdamOptions(double lr = 1e-3) : lr_(lr) {}
  AdamOptions& betas(double b1, double b2) {
    beta1_ = b1, beta2_ = b2;
    return *this;
  }
  AdamOptions& eps(double e) {
    eps_ = e;
    return *this;
  }
  AdamOptions& weight_decay(double w) {
    weight_decay_ = w;
    return *this;
  }
  double lr_, beta1_ = 0.9, beta2_ = 0.999, eps_ = 1e-8, weight_decay_ = 0;
};

template <class T>
class Adam : public Optimizer<T> {
 public:
  Adam(typename Optimizer<T>::NamedParams params, const AdamOptions& options);
  void step() override;
  const char* type() const override { return "adam"; }

 private:
  AdamOptions options_;
};

// Scales every gradient so that their global L2 norm is at most max_norm (factor
// min(1, max_norm / (norm + 1e-6)), as torch.nn.utils.clip_grad_norm_); returns the norm before.
template <class T>
double clip_grad_norm(const std::vector<Var<T>*>& params, double max_norm);

// Learning rate at a step: during the first warmup_steps it ramps linearly, base_lr (step + 1) /
// warmup_steps (milestones do not apply yet); afterwards base_lr times gamma for every milestone
// fraction of total_steps already reached (the paper: x0.1 at 70% and 90% of training).
struct StepDecaySchedule {
  double base_lr = 1e-3;
  int64_t total_steps = 1;
  std::vector<double> milestones = {0.7, 0.9};  // fractions of total_steps
  double gamma = 0.1;
  int64_t warmup_steps = 0;
  double lr(int64_t step) const;
};

}  // namespace pnp
