// LSTM; see lstm.h.
#include "layers/lstm.h"

#include <cmath>

#include "autograd/error.h"
#include "autograd/ops/nn_ops.h"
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
  PNP_CHECK(x.dim() == 3 && x.size(2) == options_.input_, "LSTM(", options_.input_, ", ", options_.hidden_, "): input must be [B, T, ",
            options_.input_, "], got ", shape_str(x.shape()));
  const int64_t b = x.size(0), steps = x.size(1);
  if (lengths.defined()) {
    PNP_CHECK(lengths.shape() == Shape{b}, "LSTM: lengths must be [", b, "], got ", shape_str(lengths.shape()));
    for (int64_t i = 0; i < b; ++i)
      PNP_CHECK(lengths[i] >= 0 && lengths[i] <= steps, "LSTM: length ", lengths[i], " of sequence ", i, " is outside [0, ", steps, "]");
  }
  PNP_CHECK(steps > 0, "LSTM: the input has no time steps (", shape_str(x.shape()), ")");
  // All steps' input projections in one GEMM, then the recurrence as one fused op.
  std::vector<Var<T>> r = lstm_sequence(linear(x, *w_ih_, *b_ih_), *w_hh_, *b_hh_, lengths);
  return {r[0], r[1], r[2]};
}

template class LSTM<float>;
template class LSTM<double>;

}  // namespace pnp
