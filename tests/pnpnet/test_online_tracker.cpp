// PnPNet's online entry point (OnlinePnPNet): a fresh model, whose refinement and forecast output
// layers start at zero (tracking.heads.zero_init_outputs), reports its own detections' boxes
// unchanged with forecasts at the current position (one frame: every track is a newborn, with no
// velocity), and with tracking.residual_score their scores too; without the residual every score
// is 0.5. Reset starts the ids again. Also: the weights of the velocity fit the forecasts start
// from (Note [Forecast on velocity]).
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "autograd/autograd.h"
#include "common/voxels.h"
#include "pnpnet/online_tracker.h"
#include "pnpnet/online_tracker_detail.h"

using namespace pnp;
using pnp::testing::random_voxels;

namespace {

struct Tiny {
  BackboneConfig backbone;
  HeaderConfig header;
  TrackerConfig tracker;
  DetectionGrid grid;
  Tiny() {
    backbone.input_channels = 4, backbone.stem_channels = {4, 4}, backbone.scale_channels = {4, 4, 4};
    backbone.cross_scale_modules = 1, backbone.output_channels = 4, backbone.norm_groups = 2;
    header.layers = 1, header.channels = 4, header.classes = 1, header.norm_groups = 2;
    TrackHeadsConfig& h = tracker.heads;
    h.object_feature = 3, h.merge_hidden = {4}, h.trajectory_feature = 3, h.pair_hidden = {4}, h.unary_hidden = {3};
    h.refine_hidden = {4}, h.predict_hidden = {4}, h.refine_waypoints = 2, h.forecast_waypoints = 2;
    tracker.track_length = 3, tracker.feature_memory = 3;
    grid.x_min = -4, grid.y_min = -4, grid.cell_x = 1, grid.cell_y = 1, grid.rows = 8, grid.columns = 8;
  }
};

}  // namespace

TEST(OnlinePnPNet, AFreshModelReportsItsDetectionsUnchanged) {
  Tiny c;
  c.tracker.residual_score = true;
  Rng rng(7);
  PnPNet<float> model(c.backbone, c.header, c.tracker, rng);
  const OccupiedVoxels voxels = random_voxels(4, 32, 32, 0.08, 3);
  const DecodeConfig decode;
  std::vector<Detection> detections;
  {
    NoGradGuard no_grad;
    detections = decode_detections(model.forward(voxels).value(), c.grid, decode);
  }
  ASSERT_GT(detections.size(), 2u);
  OnlinePnPNet<float> online(model, c.grid, decode, 0.5);
  const std::vector<TrackReport> reports = online.step(voxels, TrackerFrame{});
  ASSERT_EQ(reports.size(), detections.size());  // the detections are NMSed already: the tracks' NMS keeps them all
  std::set<int64_t> ids;
  for (const TrackReport& r : reports) {
    ids.insert(r.id);
    bool found = false;
    for (const Detection& d : detections)
      found |= std::abs(r.box_ego.x - d.box.x) < 1e-5 && std::abs(r.box_ego.y - d.box.y) < 1e-5 && std::abs(r.score - d.score) < 1e-6;
    EXPECT_TRUE(found) << "track " << r.id << " at (" << r.box_ego.x << ", " << r.box_ego.y << ") score " << r.score;
    ASSERT_EQ(r.forecast_ego.size(), 2u);
    for (const auto& p : r.forecast_ego) EXPECT_NEAR(std::hypot(p[0] - r.box_ego.x, p[1] - r.box_ego.y), 0.0, 1e-5);
  }
  EXPECT_EQ(ids.size(), reports.size());
  online.reset();
  EXPECT_EQ(online.step(voxels, TrackerFrame{}).front().id, 0);
}

TEST(OnlinePnPNet, WithoutTheResidualAFreshModelScoresEveryTrackOneHalf) {
  Tiny c;
  c.tracker.residual_score = false;
  Rng rng(7);
  PnPNet<float> model(c.backbone, c.header, c.tracker, rng);
  OnlinePnPNet<float> online(model, c.grid, DecodeConfig{}, 0.5);
  const std::vector<TrackReport> reports = online.step(random_voxels(4, 32, 32, 0.08, 3), TrackerFrame{});
  ASSERT_FALSE(reports.empty());
  for (const TrackReport& r : reports) EXPECT_DOUBLE_EQ(r.score, 0.5);
}

TEST(OnlineTracker, TheVelocityFitRecoversAConstantVelocityAndIsAFiniteDifferenceForTwoPositions) {
  // Note [Forecast on velocity]: the weights of the least-squares slope.
  const std::vector<double> seconds = {-0.4, -0.3, -0.2, -0.1, 0.0};
  const std::vector<double> w = detail::slope_weights(seconds);
  double slope = 0, sum = 0;
  for (size_t k = 0; k < seconds.size(); ++k) slope += w[k] * (2.5 - 3.0 * seconds[k]), sum += w[k];
  EXPECT_NEAR(slope, -3.0, 1e-12);  // p = 2.5 - 3 t
  EXPECT_NEAR(sum, 0.0, 1e-12);     // a constant offset has no velocity
  const std::vector<double> two = detail::slope_weights({-0.1, 0.0});
  EXPECT_NEAR(two[0], -10.0, 1e-12);
  EXPECT_NEAR(two[1], 10.0, 1e-12);
  for (double x : detail::slope_weights({0.0})) EXPECT_EQ(x, 0.0);       // a newborn
  for (double x : detail::slope_weights({0.0, 0.0})) EXPECT_EQ(x, 0.0);  // no spread in time
}
