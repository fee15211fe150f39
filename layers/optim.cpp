// Optimizers, clipping and schedule; update rules in optim.h.
#include "layers/optim.h"

#include <cmath>

#include "autograd/error.h"

namespace pnp {

template <class T>
Optimizer<T>::Optimizer(NamedParams params, double lr) : params_(std::move(params)), lr_(lr), lr_scale_(params_.size(), 1.0) {
  // State is kept by parameter name: two parameters of one name would share their moments.
  for (size_t i = 0; i < params_.size(); ++i)
    for (size_t j = 0; j < i; ++j)
      PNP_CHECK(params_[i].first != params_[j].first, "optimizer: two parameters are named '", params_[i].first,
                "' (give each a unique name, e.g. from one module's named_parameters())");
}

template <class T>
size_t Optimizer<T>::set_lr_scale(const std::string& module, double scale) {
  PNP_CHECK(std::isfinite(scale) && scale >= 0, "optimizer: the rate scale of '", module, "' must be finite and >= 0, got ", scale);
  size_t count = 0;
  for (size_t i = 0; i < params_.size(); ++i) {
    const std::string& name = params_[i].first;
    if (name != module && name.rfind(module + ".", 0) != 0) continue;
    lr_scale_[i] = scale;
    ++count;
  }
  return count;
}

template <class T>
void Optimizer<T>::zero_grad() {
  for (auto& [name, p] : params_) p->zero_grad();
}

template <class T>
Tensor<T>& Optimizer<T>::state(const std::string& kind, size_t i, const Shape* shape) {
  const std::string key = kind + "/" + params_[i].first;
  auto it = state_.find(key);
  if (it == state_.end()) it = state_.emplace(key, Tensor<T>::zeros(shape ? *shape : params_[i].second->shape())).first;
  return it->second;
}

template <class T>
bool Optimizer<T>::has_state(const std::string& kind, size_t i) const {
  return state_.count(kind + "/" + params_[i].first) > 0;
}

template <class T>
std::vector<std::pair<std::string, Tensor<T>*>> Optimizer<T>::named_state() {
  std::vector<std::pair<std::string, Tensor<T>*>> out;
  for (auto& [key, tensor] : state_) out.emplace_back(key, &tensor);
  return out;
}

template <class T>
std::string Optimizer<T>::check_state(const std::string& key, const Shape& shape) const {
  const size_t slash = key.find('/');
  if (slash == std::string::npos) return "'" + key + "' is not of the form kind/parameter";
  const std::string kind = key.substr(0, slash), name = key.substr(slash + 1);
  for (const auto& [pname, p] : params_) {
    if (pname != name) continue;
    const Shape want = kind == "step" ? Shape{} : p->shape();
    if (shape != want) return "'" + key + "' has shape " + shape_str(shape) + ", expected " + shape_str(want);
    return "";
  }
  return "'" + key + "' names no parameter of this optimizer";
}

template <class T>
void Optimizer<T>::load_state(const std::string& key, Tensor<T> value) {
  const std::string problem = check_state(key, value.shape());
  PNP_CHECK(problem.empty(), "optimizer state ", problem);
  state_[key] = std::move(value);
}

template <class T>
SGD<T>::SGD(typename Optimizer<T>::NamedParams params, const SGDOptions& o) : Optimizer<T>(std::move(params), o.lr_), options_(o) {
  PNP_CHECK(!o.nesterov_ || (o.momentum_ > 0 && o.dampening_ == 0), "SGD: nesterov needs momentum > 0 and dampening 0");
}

template <class T>
void SGD<T>::step() {
  NoGradGuard no_grad;
  const double mom = options_.momentum_, damp = options_.dampening_, wd = options_.weight_decay_;
  for (size_t i = 0; i < this->params_.size(); ++i) {
    Var<T>& p = *this->params_[i].second;
    if (!p.has_grad()) continue;
    Tensor<T>& value = p.mutable_value();
    Tensor<T> d = p.grad().clone();
    if (wd != 0) d.array() += T(wd) * value.array();
    if (mom != 0) {
      const bool first = !this->has_state("momentum_buffer", i);
      Tensor<T>& buf = this->state("momentum_buffer", i);
      if (first)
        buf.copy_from(d);
      else
        buf.array() = T(mom) * buf.array() + T(1 - damp) * d.array();
      if (options_.nesterov_)
        d.array() += T(mom) * buf.array();
      else
        d.copy_from(buf);
    }
    value.array() -= T(this->lr_of(i)) * d.array();
  }
  ++this->steps_;
}

template <class T>
Adam<T>::Adam(typename Optimizer<T>::NamedParams params, const AdamOptions& o) : Optimizer<T>(std::move(params), o.lr_), options_(o) {
  PNP_CHECK(o.beta1_ >= 0 && o.beta1_ < 1 && o.beta2_ >= 0 && o.beta2_ < 1 && o.eps_ >= 0, "Adam: betas must be in [0, 1) and eps >= 0");
}

template <class T>
void Adam<T>::step() {
  NoGradGuard no_grad;
  const double b1 = options_.beta1_, b2 = options_.beta2_, wd = options_.weight_decay_;
  for (size_t i = 0; i < this->params_.size(); ++i) {
    Var<T>& p = *this->params_[i].second;
    if (!p.has_grad()) continue;
    Tensor<T>& value = p.mutable_value();
    Tensor<T>& m = this->state("exp_avg", i);
    Tensor<T>& v = this->state("exp_avg_sq", i);
    const Shape scalar{};
    Tensor<T>& count = this->state("step", i, &scalar);
    count[0] += T(1);  // per-parameter step count, as PyTorch keeps it
    const double t = double(count[0]);
    Tensor<T> g = p.grad().clone();
    if (wd != 0) g.array() += T(wd) * value.array();
    m.array() = T(b1) * m.array() + T(1 - b1) * g.array();
    v.array() = T(b2) * v.array() + T(1 - b2) * g.array().square();
    const double bc1 = 1 - std::pow(b1, t), bc2 = 1 - std::pow(b2, t);
    const T step_size = T(this->lr_of(i) / bc1), sqrt_bc2 = T(std::sqrt(bc2)), eps = T(options_.eps_);
    value.array() -= step_size * m.array() / (v.array().sqrt() / sqrt_bc2 + eps);
  }
  ++this->steps_;
}

template <class T>
double clip_grad_norm(const std::vector<Var<T>*>& params, double max_norm) {
  double sq = 0;
  for (const Var<T>* p : params)
    if (p->has_grad()) sq += double(p->grad().array().template cast<double>().square().sum());
  const double norm = std::sqrt(sq);
  const double factor = max_norm / (norm + 1e-6);
  if (factor < 1)
    for (Var<T>* p : params)
      if (p->has_grad()) p->mutable_grad().array() *= T(factor);
  return norm;
}

double StepDecaySchedule::lr(int64_t step) const {
  if (warmup_steps > 0 && step < warmup_steps) return base_lr * double(step + 1) / double(warmup_steps);
  double lr = base_lr;
  for (double m : milestones)
    if (double(step) >= m * double(total_steps)) lr *= gamma;
  return lr;
}

template class Optimizer<float>;
template class Optimizer<double>;
template class SGD<float>;
template class SGD<double>;
template class Adam<float>;
template class Adam<double>;
template double clip_grad_norm(const std::vector<Var<float>*>&, double);
template double clip_grad_norm(const std::vector<Var<double>*>&, double);

}  // namespace pnp
