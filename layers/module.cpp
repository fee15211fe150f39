// Module bookkeeping; see module.h.
#include "layers/module.h"

#include "autograd/error.h"

namespace pnp {

template <class T>
void Module<T>::check_new_name(const std::string& name) const {
  PNP_CHECK(!name.empty() && name.find('.') == std::string::npos, "Module: invalid name '", name,
            "' (non-empty, no dots: dots join the names of nested modules)");
  for (const auto& p : params_) PNP_CHECK(p.first != name, "Module: '", name, "' is already a parameter");
  for (const auto& b : buffers_) PNP_CHECK(b.first != name, "Module: '", name, "' is already a buffer");
  for (const auto& c : children_) PNP_CHECK(c.first != name, "Module: '", name, "' is already a submodule");
}

template <class T>
Var<T>& Module<T>::register_parameter(const std::string& name, Tensor<T> value) {
  check_new_name(name);
  params_.emplace_back(name, Var<T>::parameter(std::move(value)));
  return params_.back().second;
}

template <class T>
Tensor<T>& Module<T>::register_buffer(const std::string& name, Tensor<T> value) {
  check_new_name(name);
  buffers_.emplace_back(name, std::move(value));
  return buffers_.back().second;
}

template <class T>
void Module<T>::collect(const std::string& prefix, std::vector<std::pair<std::string, Var<T>*>>* params,
                        std::vector<std::pair<std::string, Tensor<T>*>>* buffers) {
  if (params)
    for (auto& [name, var] : params_) params->emplace_back(prefix + name, &var);
  if (buffers)
    for (auto& [name, tensor] : buffers_) buffers->emplace_back(prefix + name, &tensor);
  for (auto& [name, child] : children_) child->collect(prefix + name + ".", params, buffers);
}

template <class T>
std::vector<std::pair<std::string, Var<T>*>> Module<T>::named_parameters() {
  std::vector<std::pair<std::string, Var<T>*>> out;
  collect("", &out, nullptr);
  return out;
}

template <class T>
std::vector<std::pair<std::string, Tensor<T>*>> Module<T>::named_buffers() {
  std::vector<std::pair<std::string, Tensor<T>*>> out;
  collect("", nullptr, &out);
  return out;
}

template <class T>
std::vector<Var<T>*> Module<T>::parameters() {
  std::vector<Var<T>*> out;
  for (auto& [name, var] : named_parameters()) out.push_back(var);
  return out;
}

template <class T>
int64_t Module<T>::parameter_count() {
  int64_t n = 0;
  for (auto& [name, var] : named_parameters()) n += var->numel();
  return n;
}

template <class T>
void Module<T>::train(bool on) {
  training_ = on;
  for (auto& [name, child] : children_) child->train(on);
}

template <class T>
void Module<T>::zero_grad() {
  for (auto& [name, var] : named_parameters()) var->zero_grad();
}

template class Module<float>;
template class Module<double>;

}  // namespace pnp
