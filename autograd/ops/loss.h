// Losses. Targets, weights, masks and labels are plain tensors (constants).
//   smooth_l1(pred, target, beta)   l = 0.5 d^2 / beta if |d| < beta else |d| - 0.5 beta, d = pred - target
//                                   (beta = 0: plain |d|; PyTorch smooth_l1_loss)
//   bce_with_logits(x, t, weight, mask)
//                                   l = w (max(x, 0) - x t + log(1 + e^-|x|)); elements with mask 0 are
//                                   dropped; Mean divides by the number of kept elements
//                                   (PyTorch BCEWithLogits with weight = w * mask, sum / mask.sum())
//   softmax_cross_entropy(x [N, C], labels [N])
//                                   l_n = logsumexp(x_n) - x_n[label_n]; labels equal to ignore_index
//                                   are dropped (PyTorch cross_entropy)
//   max_margin(scores, pairs [P, 2], m)
//                                   mean over pairs (i, j) of max(0, m - (a_i - a_j)), with a the
//                                   flattened scores; 0 for no pairs (PnPNet's L_score)
#pragma once

#include "autograd/var.h"

namespace pnp {

enum class Reduction { None, Mean, Sum };

template <class T>
Var<T> smooth_l1(const Var<T>& pred, const Tensor<T>& target, double beta = 1.0, Reduction reduction = Reduction::Mean);

template <class T>
Var<T> bce_with_logits(const Var<T>& logits, const Tensor<T>& targets, const Tensor<T>& weights = Tensor<T>(),
                       const MaskTensor& mask = MaskTensor(), Reduction reduction = Reduction::Mean);

template <class T>
Var<T> softmax_cross_entropy(const Var<T>& logits, const IndexTensor& labels, int64_t ignore_index = -100,
                             Reduction reduction = Reduction::Mean);

template <class T>
Var<T> max_margin(const Var<T>& scores, const IndexTensor& pairs, double margin);

}  // namespace pnp
