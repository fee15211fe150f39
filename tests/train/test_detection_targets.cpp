// Detection targets (Appendix B's IoU rule with hand-worked IoUs), decoding the targets back into
// the boxes (in float and double alike), the hard-negative loss, and its gradient in double.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/autograd.h"
#include "autograd/gradcheck.h"
#include "data/clips.h"
#include "train/detection_targets.h"

using namespace pnp;

namespace {

DetectionGrid small_grid() {
  DetectionGrid g;
  g.x_min = -10, g.y_min = -10, g.cell_x = 0.625, g.cell_y = 0.625, g.rows = 32, g.columns = 32;
  return g;
}

BoxLabel car(double x, double y, double yaw, bool points = true) {
  BoxLabel b;
  b.x = x, b.y = y, b.width = 1.9, b.length = 4.5, b.height = 1.6, b.yaw = yaw;
  b.class_index = 0, b.in_range = true, b.has_points = points, b.num_lidar_pts = points ? 50 : 0;
  return b;
}

int8_t label_at(const DetectionTargets& t, const DetectionGrid& g, double x, double y) {
  const int64_t c = int64_t(std::floor((x - g.x_min) / g.cell_x)), r = int64_t(std::floor((y - g.y_min) / g.cell_y));
  return t.label[size_t(r * g.columns + c)];
}

}  // namespace

TEST(DetectionTargets, IouRuleAroundABox) {
  const DetectionGrid g = small_grid();
  // A car exactly on the centre of cell (row 16, col 16): x = y = 0.3125.
  const DetectionTargets t = make_detection_targets({car(0.3125, 0.3125, 0)}, g, 1);
  EXPECT_EQ(t.positives, 1);
  EXPECT_EQ(label_at(t, g, 0.3125, 0.3125), 1);
  // One cell along the length: IoU (4.5 - 0.625) / (4.5 + 0.625) = 0.756 -> ignored.
  EXPECT_EQ(label_at(t, g, 0.3125 + 0.625, 0.3125), -1);
  // One cell across: (1.9 - 0.625) / (1.9 + 0.625) = 0.505 -> ignored; two across: 0.21 -> negative.
  EXPECT_EQ(label_at(t, g, 0.3125, 0.3125 + 0.625), -1);
  EXPECT_EQ(label_at(t, g, 0.3125, 0.3125 + 1.25), 0);
  EXPECT_EQ(label_at(t, g, 5, 5), 0);
  // The regression target of the positive: zero offset, log sizes, heading 0.
  const double* reg = &t.regression[size_t((16 * g.columns + 16) * kBoxParams)];
  EXPECT_NEAR(reg[0], 0, 1e-6);
  EXPECT_NEAR(reg[2], std::log(1.9), 1e-6);
  EXPECT_NEAR(reg[3], std::log(4.5), 1e-6);
  EXPECT_NEAR(reg[5], 1.0, 1e-6);
}

TEST(DetectionTargets, BestCellAndIgnoredBoxes) {
  const DetectionGrid g = small_grid();
  // Centre 0.3 m off a cell centre across the car: no cell reaches IoU 0.9; the best one is positive.
  TargetConfig strict;
  strict.best_cell_positive = false;
  EXPECT_EQ(make_detection_targets({car(0.3125, 0.6125, 0)}, g, 1, strict).positives, 0);
  const DetectionTargets t = make_detection_targets({car(0.3125, 0.6125, 0)}, g, 1);
  EXPECT_EQ(t.positives, 1);
  EXPECT_EQ(label_at(t, g, 0.3125, 0.6125), 1);
  // A car without points: its cells are ignored, never negative or positive.
  const DetectionTargets e = make_detection_targets({car(0.3125, 0.3125, 0, false)}, g, 1);
  EXPECT_EQ(e.positives, 0);
  EXPECT_EQ(label_at(e, g, 0.3125, 0.3125), -1);
  // A label of another class is not a target.
  BoxLabel other = car(0.3125, 0.3125, 0);
  other.class_index = -1;
  EXPECT_EQ(make_detection_targets({other}, g, 1).positives, 0);
}

TEST(DetectionTargets, DecodingTheTargetsGivesTheBoxesBack) {
  const DetectionGrid g = small_grid();
  const std::vector<BoxLabel> cars = {car(0.3125, 0.3125, 0.4), car(-5.1, 3.3, -2.0), car(6.0, -6.2, 3.0)};
  const DetectionTargets t = make_detection_targets(cars, g, 1);
  EXPECT_EQ(t.positives, 3);
  const int64_t pixels = g.rows * g.columns;
  Tensor<float> header = Tensor<float>::zeros({1, 7, g.rows, g.columns});
  for (int64_t p = 0; p < pixels; ++p) {
    header.data()[6 * pixels + p] = t.label[size_t(p)] == 1 ? 8.f : -8.f;
    for (int k = 0; k < 6; ++k) header.data()[k * pixels + p] = float(t.regression[size_t(p * 6 + k)]);
  }
  const std::vector<Detection> d = decode_detections(header, g, DecodeConfig{});
  ASSERT_EQ(d.size(), 3u);
  // The double decoding of the same values gives the same detections.
  Tensor<double> header_d = Tensor<double>::empty(header.shape());
  for (int64_t i = 0; i < header.numel(); ++i) header_d.data()[i] = double(header.data()[i]);
  const std::vector<Detection> dd = decode_detections(header_d, g, DecodeConfig{});
  ASSERT_EQ(dd.size(), d.size());
  for (size_t k = 0; k < d.size(); ++k) {
    EXPECT_EQ(dd[k].row, d[k].row);
    EXPECT_EQ(dd[k].column, d[k].column);
    EXPECT_DOUBLE_EQ(dd[k].box.x, d[k].box.x);
    EXPECT_DOUBLE_EQ(dd[k].score, d[k].score);
  }
  for (const Detection& det : d) {
    const BoxLabel* nearest = &cars[0];
    for (const BoxLabel& c : cars)
      if (std::hypot(c.x - det.box.x, c.y - det.box.y) < std::hypot(nearest->x - det.box.x, nearest->y - det.box.y)) nearest = &c;
    EXPECT_LT(std::hypot(nearest->x - det.box.x, nearest->y - det.box.y), 1e-5);
    EXPECT_NEAR(det.box.length, nearest->length, 1e-5);
    EXPECT_NEAR(std::remainder(det.box.yaw - nearest->yaw, 2 * M_PI), 0, 1e-5);
    EXPECT_NEAR(det.score, 1 / (1 + std::exp(-8.0)), 1e-9);
  }
}

TEST(DetectionLoss, HardNegativesAndTerms) {
  const DetectionGrid g = small_grid();
  const DetectionTargets t = make_detection_targets({car(0.3125, 0.3125, 0)}, g, 1);
  Rng rng(1);
  Var<float> header = Var<float>::parameter(Tensor<float>::normal({1, 7, g.rows, g.columns}, rng, 0, 0.1f));
  DetectionLossConfig config;
  config.min_negatives = 10;
  config.negative_ratio = 3.0;
  const DetectionLoss<float> loss = detection_loss(header, t, config);
  EXPECT_EQ(loss.positives, 1);
  EXPECT_EQ(loss.negatives, 10);
  EXPECT_GT(loss.classification.item(), 0);
  EXPECT_GT(loss.regression.item(), 0);
  loss.total.backward();
  // Only the positive's box terms and the selected cells' logits get gradients.
  int64_t logit_grads = 0, box_grads = 0;
  const int64_t pixels = g.rows * g.columns;
  for (int64_t p = 0; p < pixels; ++p) {
    logit_grads += header.grad().data()[6 * pixels + p] != 0;
    for (int k = 0; k < 6; ++k) box_grads += header.grad().data()[k * pixels + p] != 0;
  }
  EXPECT_EQ(logit_grads, 11);
  EXPECT_EQ(box_grads, 6);
}

TEST(DetectionLoss, GradientInDouble) {
  // Two classes on a small grid; hard-negative selection and the positives fixed by the values.
  DetectionGrid g = small_grid();
  g.rows = g.columns = 12, g.x_min = g.y_min = -3.75;
  BoxLabel a = car(0.3125, 0.3125, 0.3), b = car(-1.9, 1.2, -1.0);
  b.class_index = 1;
  const DetectionTargets t = make_detection_targets({a, b}, g, 2);
  ASSERT_EQ(t.positives, 2);
  DetectionLossConfig config;
  config.min_negatives = 30;
  Rng rng(5);
  const Tensor<double> header = Tensor<double>::normal({1, 14, g.rows, g.columns}, rng, 0, 1);
  GradcheckOptions options;
  options.input_names = {"header"};
  const GradcheckResult r = gradcheck(
      "detection_loss", [&](const std::vector<Var<double>>& v) { return detection_loss(v[0], t, config).total; }, {header}, options);
  EXPECT_TRUE(r.ok) << r.message;
  EXPECT_GE(r.comparisons, header.numel());
}
