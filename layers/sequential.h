// Sequential: layers applied in order, registered as "0", "1", ... (PyTorch's keys), and the
// parameter-free activation layer that goes in one.
#pragma once

#include "layers/linear.h"
#include "layers/module.h"

namespace pnp {

template <class T>
class Sequential : public Layer<T> {
 public:
  Sequential() = default;
  // Appends a layer under the next index and returns it.
  template <class L>
  std::shared_ptr<L> push_back(std::shared_ptr<L> layer) {
    layers_.push_back(this->register_module(std::to_string(layers_.size()), layer));
    return layer;
  }
  Var<T> forward(const Var<T>& x) override {
    Var<T> h = x;
    for (const auto& layer : layers_) h = layer->forward(h);
    return h;
  }
  size_t size() const { return layers_.size(); }

 private:
  std::vector<std::shared_ptr<Layer<T>>> layers_;
};

template <class T>
class ActivationLayer : public Layer<T> {
 public:
  explicit ActivationLayer(Activation a, double negative_slope = 0.01) : activation_(a), slope_(negative_slope) {}
  Var<T> forward(const Var<T>& x) override { return activate(x, activation_, slope_); }

 private:
  Activation activation_;
  double slope_;
};

}  // namespace pnp
