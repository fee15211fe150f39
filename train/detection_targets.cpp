// Detection targets and loss; see detection_targets.h.
#include "train/detection_targets.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "autograd/error.h"
#include "autograd/ops/elementwise.h"
#include "autograd/ops/index_ops.h"
#include "autograd/ops/loss.h"
#include "autograd/ops/reduce.h"
#include "autograd/ops/shape_ops.h"
#include "autograd/profiler.h"

namespace pnp {

DetectionTargets make_detection_targets(const std::vector<BoxLabel>& labels, const DetectionGrid& grid, int64_t classes,
                                        const TargetConfig& config) {
  PNP_PROFILE_REGION("detection targets");
  DetectionTargets t;
  t.classes = classes, t.rows = grid.rows, t.columns = grid.columns;
  const int64_t pixels = grid.rows * grid.columns;
  t.label.assign(size_t(classes * pixels), 0);
  t.box.assign(size_t(classes * pixels), -1);
  t.regression.assign(size_t(classes * pixels * kBoxParams), 0.f);
  std::vector<double> best_iou(size_t(classes * pixels), 0.0);  // over trainable boxes
  std::vector<bool> near_ignored(size_t(classes * pixels), false);
  // A box's best cell made positive by best_cell_positive: kept unless another box is a real
  // positive (IoU > positive_iou) there.
  std::vector<bool> forced(size_t(classes * pixels), false);

  for (int32_t b = 0; b < int32_t(labels.size()); ++b) {
    const BoxLabel& l = labels[size_t(b)];
    if (l.class_index < 0 || l.class_index >= classes) continue;
    const bool trainable = l.in_range && l.has_points;
    const BevBox box{l.x, l.y, l.width, l.length, l.yaw};
    const double reach = 0.5 * std::hypot(l.width, l.length);
    const int64_t c0 = std::max<int64_t>(0, int64_t(std::floor((l.x - reach - grid.x_min) / grid.cell_x)));
    const int64_t c1 = std::min<int64_t>(grid.columns - 1, int64_t(std::floor((l.x + reach - grid.x_min) / grid.cell_x)));
    const int64_t r0 = std::max<int64_t>(0, int64_t(std::floor((l.y - reach - grid.y_min) / grid.cell_y)));
    const int64_t r1 = std::min<int64_t>(grid.rows - 1, int64_t(std::floor((l.y + reach - grid.y_min) / grid.cell_y)));
    double best = -1;
    int64_t best_cell = -1;
    for (int64_t r = r0; r <= r1; ++r)
      for (int64_t c = c0; c <= c1; ++c) {
        BevBox moved = box;
        moved.x = grid.centre_x(c);
        moved.y = grid.centre_y(r);
        const double iou = bev_iou(moved, box);
        const size_t cell = size_t(l.class_index * pixels + r * grid.columns + c);
        if (!trainable) {
          if (iou >= config.negative_iou) near_ignored[cell] = true;
          continue;
        }
        if (iou > best) best = iou, best_cell = int64_t(cell);
        if (iou >= config.negative_iou && iou > best_iou[cell] && (!forced[cell] || iou > config.positive_iou)) {
          best_iou[cell] = iou;
          t.box[cell] = b;
          forced[cell] = false;
        }
      }
    if (trainable && config.best_cell_positive && best_cell >= 0 && !forced[size_t(best_cell)] &&
        best_iou[size_t(best_cell)] < config.positive_iou) {
      // The best cell of this box becomes positive for it unless a better-matching box has it.
      if (t.box[size_t(best_cell)] == b || best_iou[size_t(best_cell)] <= best) {
        t.box[size_t(best_cell)] = b;
        best_iou[size_t(best_cell)] = best;
        forced[size_t(best_cell)] = true;
      }
    }
  }
  for (int64_t cell = 0; cell < classes * pixels; ++cell) {
    const double iou = best_iou[size_t(cell)];
    if (t.box[size_t(cell)] >= 0 && (iou > config.positive_iou || forced[size_t(cell)])) {
      t.label[size_t(cell)] = 1;
      ++t.positives;
      const BoxLabel& l = labels[size_t(t.box[size_t(cell)])];
      const int64_t p = cell % pixels, r = p / grid.columns, c = p % grid.columns;
      double* reg = &t.regression[size_t(cell * kBoxParams)];
      reg[0] = (l.x - grid.centre_x(c)) / grid.cell_x;
      reg[1] = (l.y - grid.centre_y(r)) / grid.cell_y;
      reg[2] = std::log(std::max(l.width, 1e-3));
      reg[3] = std::log(std::max(l.length, 1e-3));
      reg[4] = std::sin(l.yaw);
      reg[5] = std::cos(l.yaw);
    } else {
      t.box[size_t(cell)] = -1;
      if (iou >= config.negative_iou || near_ignored[size_t(cell)]) t.label[size_t(cell)] = -1;
    }
  }
  return t;
}

template <class T>
DetectionLoss<T> detection_loss(const Var<T>& header, const DetectionTargets& t, const DetectionLossConfig& config) {
  const int64_t C = t.classes, pixels = t.rows * t.columns;
  PNP_CHECK(header.shape() == (Shape{1, C * (kBoxParams + 1), t.rows, t.columns}), "detection_loss: header ", shape_str(header.shape()),
            " does not match the targets (", C, " classes on ", t.rows, " x ", t.columns, ")");
  const Var<T> per_class = reshape(header, {C, kBoxParams + 1, pixels});                         // [C, 7, HW]
  const Var<T> logits = reshape(slice(per_class, 1, kBoxParams, kBoxParams + 1), {C * pixels});  // [C HW]

  // Hard negatives: the negatives with the largest loss softplus(x), chosen on values (no gradient).
  const T* x = logits.value().data();
  std::vector<int64_t> negatives;
  for (int64_t i = 0; i < C * pixels; ++i)
    if (t.label[size_t(i)] == 0) negatives.push_back(i);
  const int64_t keep = std::min<int64_t>(
      int64_t(negatives.size()), std::max<int64_t>(config.min_negatives, int64_t(std::ceil(config.negative_ratio * double(t.positives)))));
  // softplus is increasing: the largest logits lose most. A NaN (a diverged model, which the
  // trainer then reports) ranks as +inf, so the order stays a strict weak ordering.
  auto key = [&](int64_t i) { return std::isnan(x[i]) ? std::numeric_limits<T>::infinity() : x[i]; };
  std::partial_sort(negatives.begin(), negatives.begin() + keep, negatives.end(),
                    [&](int64_t a, int64_t b) { return key(a) != key(b) ? key(a) > key(b) : a < b; });
  Tensor<T> targets = Tensor<T>::zeros({C * pixels}), weights = Tensor<T>::zeros({C * pixels});  // [C HW]
  std::vector<int64_t> positive_rows;
  for (int64_t i = 0; i < C * pixels; ++i)
    if (t.label[size_t(i)] == 1) {
      targets.data()[i] = T(1);
      weights.data()[i] = T(1);
      positive_rows.push_back(i);
    }
  for (int64_t k = 0; k < keep; ++k) weights.data()[negatives[size_t(k)]] = T(1);
  const double normaliser = double(std::max<int64_t>(1, t.positives));
  DetectionLoss<T> out;
  out.positives = t.positives;
  out.negatives = keep;
  out.classification = bce_with_logits(logits, targets, weights, MaskTensor(), Reduction::Sum) / normaliser;
  if (!positive_rows.empty()) {
    const int64_t P = int64_t(positive_rows.size());
    const Var<T> boxes = reshape(permute(slice(per_class, 1, 0, kBoxParams), {0, 2, 1}), {C * pixels, kBoxParams});  // [C HW, 6]
    const Var<T> pred = index_select(boxes, 0, IndexTensor::from_data({P}, positive_rows));                          // [P, 6]
    Tensor<T> target = Tensor<T>::empty({P, kBoxParams});                                                            // [P, 6]
    for (int64_t k = 0; k < P; ++k)
      for (int64_t j = 0; j < kBoxParams; ++j)
        target.data()[k * kBoxParams + j] = T(t.regression[size_t(positive_rows[size_t(k)] * kBoxParams + j)]);
    out.regression = smooth_l1(pred, target, config.smooth_l1_beta, Reduction::Sum) / normaliser;
    const double beta = config.smooth_l1_beta;
    double terms[kBoxParams] = {0};
    for (int64_t k = 0; k < pred.numel(); ++k) {
      const double d = std::abs(double(pred.value().data()[k]) - double(target.data()[k]));
      terms[k % kBoxParams] += d < beta ? 0.5 * d * d / beta : d - 0.5 * beta;
    }
    out.position = (terms[0] + terms[1]) / normaliser;
    out.size = (terms[2] + terms[3]) / normaliser;
    out.heading = (terms[4] + terms[5]) / normaliser;
  } else {
    out.regression = sum(reshape(slice(per_class, 1, 0, 1), {C * pixels})) * 0.0;  // keeps the graph shape; zero
  }
  out.total = out.classification + out.regression * config.regression_weight;
  return out;
}

template DetectionLoss<float> detection_loss(const Var<float>&, const DetectionTargets&, const DetectionLossConfig&);
template DetectionLoss<double> detection_loss(const Var<double>&, const DetectionTargets&, const DetectionLossConfig&);

}  // namespace pnp
