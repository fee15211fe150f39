// LSTM; see lstm.h.
#include "layers/lstm.h"

#include <cmath>

#include "autograd/error.h"
#include "autograd/ops/elementwise.h"
#include "autograd/ops/index_ops.h"
#include "autograd/ops/nn_ops.h"
#include "autograd/ops/shape_ops.h"
#include "layers/init.h"

namespace pnp {

template <class T>
LSTM<T>::LSTM(const LSTMOptions& o, Rng* rng) : options_(o) {
  PNP_CHECK(o.input_ > 0 && o.hidden_ > 0, "LSTM: sizes must be positive, got ", o.input_, " -> ", o.hidden_);
  Rng& r = rng ? *rng : init::default_rng();
  const double bound = 1.0 / std::sqrt(double(o.hidden_));
  auto draw = [&](const Shape& shape) {
    Tensor<T> t = Tensor<T>::empty(shape);
    init::uniform(t, r, -bound, bound);
    return t;
  };
  const int64_t h4 = 4 * o.hidden_;
  w_ih_ = &this->register_parameter("weight_ih_l0", draw({h4, o.input_}));
  w_hh_ = &this->register_parameter("weight_hh_l0", draw({h4, o.hidden_}));
  b_ih_ = &this->register_parameter("bias_ih_l0", draw({h4}));
  b_hh_ = &this->register_parameter("bias_hh_l0", draw({h4}));
}

template <class T>
LSTMOutput<T> LSTM<T>::forward(const Var<T>& x, const IndexTensor& lengths) {
  PNP_CHECK(x.dim() == 3 && x.size(2) == options_.input_, "LSTM(", options_.input_, ", ", options_.hidden_,
            "): input must be [B, T, ", options_.input_, "], got ", shape_str(x.shape()));
  const int64_t b = x.size(0), steps = x.size(1), hd = options_.hidden_;
  if (lengths.defined()) {
    PNP_CHECK(lengths.shape() == Shape{b}, "LSTM: lengths must be [", b, "], got ", shape_str(lengths.shape()));
    for (int64_t i = 0; i < b; ++i)
      PNP_CHECK(lengths[i] >= 0 && lengths[i] <= steps, "LSTM: length ", lengths[i], " of sequence ", i,
                " is outside [0, ", steps, "]");
  }
  // All steps' input projections at once: [B, T, 4H].
  const std::vector<Var<T>> projected = unstack(linear(x, *w_ih_, *b_ih_), 1);  // T x [B, 4H]
  Var<T> h(Tensor<T>::zeros({b, hd})), c(Tensor<T>::zeros({b, hd}));
  std::vector<Var<T>> per_step;
  const Var<T> zero(Tensor<T>::zeros({}));
  for (int64_t t = 0; t < steps; ++t) {
    MaskTensor valid;
    if (lengths.defined()) {
      valid = MaskTensor::empty({b});
      for (int64_t i = 0; i < b; ++i) valid[i] = t < lengths[i];
    }
    const Var<T> gates = projected[size_t(t)] + linear(h, *w_hh_, *b_hh_);
    std::vector<Var<T>> hc = lstm_cell(gates, h, c, valid);
    h = hc[0];
    c = hc[1];
    // Past its length a sequence outputs 0 (its state carries on unchanged inside h, c).
    per_step.push_back(valid.defined() ? where(valid.reshape({b, 1}), h, zero) : h);
  }
  return {stack(per_step, 1), h, c};
}

template class LSTM<float>;
template class LSTM<double>;

}  // namespace pnp
