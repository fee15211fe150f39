// LSTM: one layer, PyTorch's parameters and gate order (i, f, g, o):
//   weight_ih_l0 [4H, I], weight_hh_l0 [4H, H], bias_ih_l0 [4H], bias_hh_l0 [4H], all
//   initialised U(-1/sqrt(H), 1/sqrt(H)) as PyTorch does.
// forward(x [B, T, I], lengths [B] (optional: all T)) runs a batch of ragged sequences:
//   outputs [B, T, H]: the hidden state at every step, 0 past a sequence's length (what
//   pad_packed_sequence gives); last_h, last_c [B, H]: the state after each sequence's last
//   valid step (PyTorch's h_n, c_n). The input projection of all steps is one GEMM; the
//   recurrence is one fused op (ops/nn_ops.h lstm_sequence: a GEMM and the cell update per step,
//   backpropagation through time in one backward with one GEMM for W_hh's gradient). A length of
//   0 is allowed (that sequence's state stays 0).
#pragma once

#include "layers/module.h"

namespace pnp {

struct LSTMOptions {
  LSTMOptions(int64_t input_size, int64_t hidden_size) : input_(input_size), hidden_(hidden_size) {}
  int64_t input_, hidden_;
};

template <class T>
struct LSTMOutput {
  Var<T> outputs;  // [B, T, H]
  Var<T> last_h;   // [B, H]
  Var<T> last_c;   // [B, H]
};

template <class T>
class LSTM : public Module<T> {
 public:
  explicit LSTM(const LSTMOptions& options, Rng* rng = nullptr);
  LSTMOutput<T> forward(const Var<T>& x, const IndexTensor& lengths = IndexTensor());
  int64_t hidden_size() const { return options_.hidden_; }

 private:
  LSTMOptions options_;
  Var<T>* w_ih_;
  Var<T>* w_hh_;
  Var<T>* b_ih_;
  Var<T>* b_hh_;
};

}  // namespace pnp
