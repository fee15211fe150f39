// The w/o-track baseline (pnpnet/wo_track.h, train/forecast_targets.h): its targets decode back to
// the ground-truth futures, missing futures are masked, its loss's gradient in double, and the
// model's shapes, "stays put" start and partial load from a detector.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/autograd.h"
#include "autograd/gradcheck.h"
#include "common/voxels.h"
#include "pnpnet/wo_track.h"
#include "train/forecast_targets.h"

using namespace pnp;

namespace {

DetectionGrid small_grid() {
  DetectionGrid g;
  g.x_min = -10, g.y_min = -10, g.cell_x = 0.625, g.cell_y = 0.625, g.rows = 32, g.columns = 32;
  return g;
}

// A car at (x, y) driving at (vx, vy) m/s, annotated `annotated` of its `waypoints` 0.5 s steps ahead.
BoxLabel moving_car(double x, double y, double vx, double vy, int64_t waypoints, int64_t annotated, int32_t cls = 0) {
  BoxLabel b;
  b.x = x, b.y = y, b.width = 1.9, b.length = 4.5, b.height = 1.6, b.yaw = std::atan2(vy, vx);
  b.class_index = cls, b.in_range = true, b.has_points = true, b.num_lidar_pts = 50;
  for (int64_t k = 1; k <= waypoints; ++k) {
    b.future.push_back({x + vx * 0.5 * double(k), y + vy * 0.5 * double(k)});
    b.future_valid.push_back(k <= annotated ? 1 : 0);
  }
  return b;
}

}  // namespace

TEST(ForecastTargets, DecodingTheTargetsGivesTheFuturesBackAndMissingOnesAreMasked) {
  const DetectionGrid g = small_grid();
  const int64_t W = 6;
  const std::vector<BoxLabel> cars = {moving_car(0.3125, 0.3125, 8, 1, W, W), moving_car(-5.1, 3.3, -3, 4, W, 2),
                                      moving_car(6.0, -6.2, 0, 0, W, 0)};
  const DetectionTargets det = make_detection_targets(cars, g, 1);
  const ForecastTargets t = make_forecast_targets(det, cars, W);
  const int64_t pixels = g.rows * g.columns;
  // A header whose regression is the detection targets', a forecast header holding the forecast
  // targets: decoding gives every car back with its annotated future.
  Tensor<float> header = Tensor<float>::zeros({1, 7, g.rows, g.columns});
  for (int64_t p = 0; p < pixels; ++p) {
    header.data()[6 * pixels + p] = det.label[size_t(p)] == 1 ? 8.f : -8.f;
    for (int k = 0; k < 6; ++k) header.data()[k * pixels + p] = float(det.regression[size_t(p * 6 + k)]);
  }
  Tensor<float> forecast = Tensor<float>::zeros({1, 2 * W, g.rows, g.columns});
  for (size_t i = 0; i < t.index.size(); ++i) forecast.data()[t.index[i]] = float(t.offset[i]);
  int64_t targets_per_car[3] = {0, 0, 0};
  for (const Detection& d : decode_detections(header, g, DecodeConfig{})) {
    size_t nearest = 0;
    for (size_t c = 0; c < cars.size(); ++c)
      if (std::hypot(cars[c].x - d.box.x, cars[c].y - d.box.y) < std::hypot(cars[nearest].x - d.box.x, cars[nearest].y - d.box.y))
        nearest = c;
    const BoxLabel& car = cars[nearest];
    const std::vector<std::array<double, 2>> future = decode_forecast(forecast, d, W);
    ASSERT_EQ(future.size(), size_t(W));
    for (int64_t k = 0; k < W; ++k) {
      if (car.future_valid[size_t(k)]) {
        EXPECT_NEAR(future[size_t(k)][0], car.future[size_t(k)][0], 1e-4) << nearest << " " << k;
        EXPECT_NEAR(future[size_t(k)][1], car.future[size_t(k)][1], 1e-4) << nearest << " " << k;
        ++targets_per_car[nearest];
      } else {  // no target there: the header's output stays where it was (0: the detection's centre)
        EXPECT_NEAR(future[size_t(k)][0], d.box.x, 1e-9);
      }
    }
  }
  EXPECT_EQ(targets_per_car[0], W);
  EXPECT_EQ(targets_per_car[1], 2);
  EXPECT_EQ(targets_per_car[2], 0);
  // Two numbers (dx, dy) per annotated waypoint of every positive cell, and nothing else.
  int64_t expected = 0;
  for (int64_t p = 0; p < pixels; ++p)
    if (det.label[size_t(p)] == 1) expected += 2 * (det.box[size_t(p)] == 0 ? W : det.box[size_t(p)] == 1 ? 2 : 0);
  EXPECT_EQ(int64_t(t.index.size()), expected);
}

TEST(ForecastTargets, TheLossSkipsMaskedWaypointsAndIsZeroWithoutTargets) {
  const DetectionGrid g = small_grid();
  const int64_t W = 3;
  const std::vector<BoxLabel> cars = {moving_car(0.3125, 0.3125, 8, 1, W, 1)};
  const DetectionTargets det = make_detection_targets(cars, g, 1);
  const ForecastTargets t = make_forecast_targets(det, cars, W);
  ASSERT_EQ(det.positives, 1);
  ASSERT_EQ(t.index.size(), 2u);  // waypoint 1 alone
  Rng rng(3);
  Var<float> forecast = Var<float>::parameter(Tensor<float>::normal({1, 2 * W, g.rows, g.columns}, rng, 0, 1));
  forecast_loss(forecast, t).backward();
  int64_t nonzero = 0;
  for (int64_t i = 0; i < forecast.value().numel(); ++i) nonzero += forecast.grad().data()[i] != 0;
  EXPECT_EQ(nonzero, 2);  // only the annotated waypoint's (dx, dy) at the positive cell
  const ForecastTargets none = make_forecast_targets(make_detection_targets({}, g, 1), {}, W);
  EXPECT_EQ(forecast_loss(forecast, none).item(), 0.f);
}

TEST(ForecastTargets, LossGradientInDouble) {
  DetectionGrid g = small_grid();
  g.rows = g.columns = 12, g.x_min = g.y_min = -3.75;
  const int64_t W = 2;
  const std::vector<BoxLabel> cars = {moving_car(0.3125, 0.3125, 6, -1, W, 2), moving_car(-1.9, 1.2, 0, 3, W, 1, 1)};
  const ForecastTargets t = make_forecast_targets(make_detection_targets(cars, g, 2), cars, W);
  Rng rng(5);
  const Tensor<double> forecast = Tensor<double>::normal({1, 2 * W * 2, g.rows, g.columns}, rng, 0, 2);
  GradcheckOptions options;
  options.input_names = {"forecast"};
  const GradcheckResult r = gradcheck(
      "forecast_loss", [&](const std::vector<Var<double>>& v) { return forecast_loss(v[0], t); }, {forecast}, options);
  EXPECT_TRUE(r.ok) << r.message;
}

TEST(WoTrackNet, ShapesStartStaysPutAndADetectorLoadsIntoIt) {
  BackboneConfig backbone;
  backbone.input_channels = 4, backbone.stem_channels = {4, 4}, backbone.scale_channels = {4, 4, 4};
  backbone.cross_scale_modules = 1, backbone.output_channels = 4, backbone.norm_groups = 2;
  HeaderConfig header;
  header.layers = 1, header.channels = 4, header.classes = 2, header.norm_groups = 2;
  Rng rng_a(1), rng_b(1);
  Detector<float> detector(backbone, header, rng_a);
  WoTrackNet<float> model(backbone, header, header, 6, rng_b);
  const OccupiedVoxels voxels = pnp::testing::random_voxels(4, 32, 32, 0.1, 2);
  const WoTrackOutput<float> out = model.forward_with_forecast(voxels);
  EXPECT_EQ(out.header.shape(), (Shape{1, 14, 8, 8}));
  EXPECT_EQ(out.forecast.shape(), (Shape{1, 24, 8, 8}));
  for (int64_t i = 0; i < out.forecast.value().numel(); ++i) EXPECT_EQ(out.forecast.value().data()[i], 0.f);
  // The detector's weights (same seed, built first) are the model's "backbone" and "header".
  const auto d = detector.named_parameters(), m = model.named_parameters();
  size_t shared = 0;
  for (const auto& [name, p] : m)
    for (const auto& [dname, dp] : d)
      if (name == dname) {
        ++shared;
        for (int64_t i = 0; i < p->value().numel(); ++i) ASSERT_EQ(p->value().data()[i], dp->value().data()[i]) << name;
      }
  EXPECT_EQ(shared, d.size());
  EXPECT_GT(m.size(), d.size());
  for (const auto& [name, p] : m)
    EXPECT_TRUE(name.rfind("backbone.", 0) == 0 || name.rfind("header.", 0) == 0 || name.rfind("forecast.", 0) == 0) << name;
}
