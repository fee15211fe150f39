// Losses; formulas in loss.h. Each computes per-element losses and their derivatives in one
// pass and saves only the derivative for backward.
#include "autograd/ops/loss.h"

#include <cmath>

#include "autograd/error.h"
#include "autograd/profiler.h"

namespace pnp {

namespace {

// Applies the reduction to per-element losses `l` whose derivatives are `dl` (scaled by
// `count` for Mean), recording one node.
template <class T>
Var<T> reduce_loss(const char* op, const Var<T>& input, Tensor<T> l, Tensor<T> dl, double count, Reduction reduction) {
  if (reduction == Reduction::None) {
    return record_op<T>(op, std::move(l), {&input}, [dl](const Tensor<T>& g, GradSink<T>& sink) {
      Tensor<T> dx = Tensor<T>::empty(dl.shape());
      dx.array() = g.array() * dl.array();
      sink.add(0, std::move(dx));
    });
  }
  double total = 0;
  for (int64_t i = 0; i < l.numel(); ++i) total += double(l[i]);
  const T scale = reduction == Reduction::Mean ? T(count > 0 ? 1.0 / count : 0.0) : T(1);
  return record_op<T>(op, Tensor<T>::scalar(T(total) * scale), {&input}, [dl, scale](const Tensor<T>& g, GradSink<T>& sink) {
    Tensor<T> dx = Tensor<T>::empty(dl.shape());
    dx.array() = dl.array() * (g[0] * scale);
    sink.add(0, std::move(dx));
  });
}

}  // namespace

template <class T>
Var<T> smooth_l1(const Var<T>& pred, const Tensor<T>& target, double beta, Reduction reduction) {
  PNP_PROFILE_OP("smooth_l1");
  check_same_shape(pred.shape(), target.shape(), "smooth_l1", "prediction and target");
  PNP_CHECK(beta >= 0, "smooth_l1: beta must be >= 0, got ", beta);
  const int64_t n = pred.numel();
  Tensor<T> l = Tensor<T>::empty(pred.shape()), dl = Tensor<T>::empty(pred.shape());
  const T b = T(beta);
  for (int64_t i = 0; i < n; ++i) {
    const T d = pred.value()[i] - target[i], ad = std::abs(d);
    if (ad < b) {
      l[i] = T(0.5) * d * d / b;
      dl[i] = d / b;
    } else {
      l[i] = ad - T(0.5) * b;
      dl[i] = T((d > 0) - (d < 0));
    }
  }
  return reduce_loss<T>("smooth_l1", pred, std::move(l), std::move(dl), double(n), reduction);
}

template <class T>
Var<T> bce_with_logits(const Var<T>& logits, const Tensor<T>& targets, const Tensor<T>& weights, const MaskTensor& mask,
                       Reduction reduction) {
  PNP_PROFILE_OP("bce_with_logits");
  check_same_shape(logits.shape(), targets.shape(), "bce_with_logits", "logits and targets");
  if (weights.defined()) check_same_shape(logits.shape(), weights.shape(), "bce_with_logits", "logits and weights");
  if (mask.defined()) check_same_shape(logits.shape(), mask.shape(), "bce_with_logits", "logits and mask");
  const int64_t n = logits.numel();
  Tensor<T> l = Tensor<T>::empty(logits.shape()), dl = Tensor<T>::empty(logits.shape());
  double kept = 0;
  for (int64_t i = 0; i < n; ++i) {
    const bool keep = !mask.defined() || mask[i];
    const T x = logits.value()[i], t = targets[i], w = weights.defined() ? weights[i] : T(1);
    if (!keep) {
      l[i] = dl[i] = T(0);
      continue;
    }
    kept += 1;
    const T sig = x >= 0 ? T(1) / (T(1) + std::exp(-x)) : std::exp(x) / (T(1) + std::exp(x));
    l[i] = w * (std::max(x, T(0)) - x * t + std::log1p(std::exp(-std::abs(x))));
    dl[i] = w * (sig - t);
  }
  return reduce_loss<T>("bce_with_logits", logits, std::move(l), std::move(dl), kept, reduction);
}

template <class T>
Var<T> softmax_cross_entropy(const Var<T>& logits, const IndexTensor& labels, int64_t ignore_index, Reduction reduction) {
  PNP_PROFILE_OP("softmax_cross_entropy");
  PNP_CHECK(logits.dim() == 2, "softmax_cross_entropy: logits must be [N, C], got ", shape_str(logits.shape()));
  const int64_t n = logits.size(0), c = logits.size(1);
  PNP_CHECK(labels.shape() == Shape{n}, "softmax_cross_entropy: labels must be [", n, "], got ", shape_str(labels.shape()));
  Tensor<T> l = Tensor<T>::empty({n}), dl = Tensor<T>::empty({n, c});
  double kept = 0;
  for (int64_t i = 0; i < n; ++i) {
    const T* row = logits.value().data() + i * c;
    T* drow = dl.data() + i * c;
    const int64_t label = labels[i];
    if (label == ignore_index) {
      l[i] = T(0);
      for (int64_t j = 0; j < c; ++j) drow[j] = T(0);
      continue;
    }
    PNP_CHECK(label >= 0 && label < c, "softmax_cross_entropy: label ", label, " at row ", i, " is outside [0, ", c,
              ") and is not ignore_index ", ignore_index);
    kept += 1;
    T top = row[0];
    for (int64_t j = 1; j < c; ++j) top = std::max(top, row[j]);
    T z = 0;
    for (int64_t j = 0; j < c; ++j) z += std::exp(row[j] - top);
    const T lse = top + std::log(z);
    l[i] = lse - row[label];
    for (int64_t j = 0; j < c; ++j) drow[j] = std::exp(row[j] - lse) - T(j == label);
  }
  // Per-row losses; the gradient of row i spreads over its C logits.
  if (reduction == Reduction::None) {
    return record_op<T>("softmax_cross_entropy", std::move(l), {&logits}, [dl, c](const Tensor<T>& g, GradSink<T>& sink) {
      Tensor<T> dx = Tensor<T>::empty(dl.shape());
      for (int64_t i = 0; i < dl.size(0); ++i)
        for (int64_t j = 0; j < c; ++j) dx[i * c + j] = g[i] * dl[i * c + j];
      sink.add(0, std::move(dx));
    });
  }
  double total = 0;
  for (int64_t i = 0; i < n; ++i) total += double(l[i]);
  const T scale = reduction == Reduction::Mean ? T(kept > 0 ? 1.0 / kept : 0.0) : T(1);
  return record_op<T>("softmax_cross_entropy", Tensor<T>::scalar(T(total) * scale), {&logits},
                      [dl, scale](const Tensor<T>& g, GradSink<T>& sink) {
                        Tensor<T> dx = Tensor<T>::empty(dl.shape());
                        dx.array() = dl.array() * (g[0] * scale);
                        sink.add(0, std::move(dx));
                      });
}

template <class T>
Var<T> max_margin(const Var<T>& scores, const IndexTensor& pairs, double margin) {
  PNP_PROFILE_OP("max_margin");
  PNP_CHECK(pairs.numel() == 0 || (pairs.dim() == 2 && pairs.size(1) == 2), "max_margin: pairs must be [P, 2], got ",
            shape_str(pairs.shape()));
  const int64_t p = pairs.numel() / 2, n = scores.numel();
  Tensor<T> dl = Tensor<T>::zeros(scores.shape());
  double total = 0;
  const T* a = scores.value().data();
  for (int64_t q = 0; q < p; ++q) {
    const int64_t i = pairs[2 * q], j = pairs[2 * q + 1];
    PNP_CHECK(i >= 0 && i < n && j >= 0 && j < n, "max_margin: pair ", q, " = (", i, ", ", j, ") indexes outside the ", n, " scores");
    const T hinge = T(margin) - (a[i] - a[j]);
    if (hinge > 0) {
      total += double(hinge);
      dl[i] -= T(1);
      dl[j] += T(1);
    }
  }
  const T scale = p > 0 ? T(1.0 / double(p)) : T(0);
  return record_op<T>("max_margin", Tensor<T>::scalar(T(total) * scale), {&scores}, [dl, scale](const Tensor<T>& g, GradSink<T>& sink) {
    Tensor<T> dx = Tensor<T>::empty(dl.shape());
    dx.array() = dl.array() * (g[0] * scale);
    sink.add(0, std::move(dx));
  });
}

#define PNP_INSTANTIATE_LOSS(T)                                                                                     \
  template Var<T> smooth_l1(const Var<T>&, const Tensor<T>&, double, Reduction);                                    \
  template Var<T> bce_with_logits(const Var<T>&, const Tensor<T>&, const Tensor<T>&, const MaskTensor&, Reduction); \
  template Var<T> softmax_cross_entropy(const Var<T>&, const IndexTensor&, int64_t, Reduction);                     \
  template Var<T> max_margin(const Var<T>&, const IndexTensor&, double);
PNP_INSTANTIATE_LOSS(float)
PNP_INSTANTIATE_LOSS(double)

}  // namespace pnp
