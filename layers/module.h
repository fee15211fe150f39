// Module: the base of every layer. Named parameters, buffers and submodules with dotted names
// (backbone.block1.conv.weight), the same keys a PyTorch state_dict has, in registration order.
// train() / eval() switch normalization behaviour only; they never change whether a parameter
// needs a gradient. Templated on the scalar: float for training, double for gradient checks.
#pragma once

#include <deque>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "autograd/var.h"

namespace pnp {

template <class T>
class Module {
 public:
  virtual ~Module() = default;
  Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  // Every parameter (named_parameters) or buffer (named_buffers) of this module and its
  // submodules, this module's own first, then each submodule's in registration order, with
  // dotted names.
  std::vector<std::pair<std::string, Var<T>*>> named_parameters();
  std::vector<std::pair<std::string, Tensor<T>*>> named_buffers();
  std::vector<Var<T>*> parameters();
  int64_t parameter_count();

  void train(bool on = true);
  void eval() { train(false); }
  bool is_training() const { return training_; }
  void zero_grad();

 protected:
  Var<T>& register_parameter(const std::string& name, Tensor<T> value);
  Tensor<T>& register_buffer(const std::string& name, Tensor<T> value);
  template <class M>
  std::shared_ptr<M> register_module(const std::string& name, std::shared_ptr<M> module) {
    check_new_name(name);
    children_.emplace_back(name, module);
    return module;
  }

 private:
  void check_new_name(const std::string& name) const;
  void collect(const std::string& prefix, std::vector<std::pair<std::string, Var<T>*>>* params,
               std::vector<std::pair<std::string, Tensor<T>*>>* buffers);

  std::deque<std::pair<std::string, Var<T>>> params_;  // deque: references stay valid
  std::deque<std::pair<std::string, Tensor<T>>> buffers_;
  std::vector<std::pair<std::string, std::shared_ptr<Module<T>>>> children_;
  bool training_ = true;
};

// A module with one input and one output, so it can sit in a Sequential.
template <class T>
class Layer : public Module<T> {
 public:
  virtual Var<T> forward(const Var<T>& x) = 0;
  Var<T> operator()(const Var<T>& x) { return forward(x); }
};

}  // namespace pnp
