// Fused neural-network ops with hand-written backwards (the layers build on them).
//   linear(x [..., in], weight [out, in], bias [out] or undefined) -> [..., out]
//       y = x W^T + b                 dx = g W, dW = g^T x, db = sum of g over rows
//   lstm_cell(gates [B, 4H], h_prev [B, H], c_prev [B, H], valid [B] mask or undefined) -> {h, c}
//       PyTorch's gate order: i, f, g, o = sigmoid, sigmoid, tanh, sigmoid of the four H-slices
//       c = f c_prev + i g, h = o tanh(c); rows with valid = 0 pass h_prev, c_prev through
//       unchanged (ragged batches: a sequence that has ended keeps its last state)
//   batch_norm2d(x [N, C, H, W], weight [C], bias [C], running mean/var [C], training, momentum, eps)
//       training: batch statistics over N, H, W (biased variance), and the running statistics
//       updated in place as PyTorch does (momentum, unbiased variance); eval: running statistics
//   group_norm(x [N, C, ...], groups, weight [C], bias [C], eps)
//       statistics over each group's C / groups channels and all spatial positions
// Weight and bias of the norms may be undefined Vars (no affine transform).
#pragma once

#include "autograd/var.h"

namespace pnp {

template <class T>
Var<T> linear(const Var<T>& x, const Var<T>& weight, const Var<T>& bias);

template <class T>
std::vector<Var<T>> lstm_cell(const Var<T>& gates, const Var<T>& h_prev, const Var<T>& c_prev, const MaskTensor& valid);

// A whole LSTM sequence as one op (forward steps, then backpropagation through time in one
// backward): xw [B, T, 4H] are the input projections x W_ih^T + b_ih of every step, the
// recurrence adds h W_hh^T + b_hh, and each step is lstm_cell's update with valid rows
// t < lengths[b] (undefined lengths: all T). Returns {outputs [B, T, H] (0 past a length),
// last h [B, H], last c [B, H]}. The backward runs the steps in reverse and computes the
// gradient of W_hh and b_hh for all steps in one GEMM.
template <class T>
std::vector<Var<T>> lstm_sequence(const Var<T>& xw, const Var<T>& w_hh, const Var<T>& b_hh, const IndexTensor& lengths);

template <class T>
Var<T> batch_norm2d(const Var<T>& x, const Var<T>& weight, const Var<T>& bias, Tensor<T>& running_mean, Tensor<T>& running_var,
                    bool training, double momentum = 0.1, double eps = 1e-5);

template <class T>
Var<T> group_norm(const Var<T>& x, int64_t groups, const Var<T>& weight, const Var<T>& bias, double eps = 1e-5);

}  // namespace pnp
