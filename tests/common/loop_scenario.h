// The whole-loop scenario the online tracker's tests share (tests/train/test_whole_loop.cpp,
// test_ablations.cpp): a tiny model (8 x 8 output grid, widths of 4, T = 3, T0 = 2) and 3 frames
// with their voxels, poses and labels, and the decisions that make a birth, a match, a
// single-object-tracking step and a death.
#pragma once

#include <array>
#include <cmath>
#include <vector>

#include "common/voxels.h"
#include "pnpnet/online_tracker.h"

namespace pnp::testing {

struct Scenario {
  BackboneConfig backbone;
  HeaderConfig header;
  TrackerConfig tracker;
  DetectionGrid grid;
  std::vector<OccupiedVoxels> voxels;
  std::vector<TrackerFrame> frames;
  std::vector<std::vector<BoxLabel>> labels;
};

// Object A drives +8 m/s along x through the cells (2, 2), (2, 3), (2, 4); object B is parked at
// cell (5, 5). The ego moves and turns a little, so every position crosses frames by the poses.
inline Scenario scenario() {
  Scenario s;
  s.backbone.input_channels = 4, s.backbone.stem_channels = {4, 4}, s.backbone.scale_channels = {4, 4, 4};
  s.backbone.cross_scale_modules = 1, s.backbone.output_channels = 4, s.backbone.norm_groups = 2;
  s.header.layers = 1, s.header.channels = 4, s.header.classes = 1, s.header.norm_groups = 2;
  TrackHeadsConfig& h = s.tracker.heads;
  h.object_feature = 3, h.merge_hidden = {4}, h.trajectory_feature = 3, h.pair_hidden = {4}, h.unary_hidden = {3};
  h.refine_hidden = {4}, h.predict_hidden = {4}, h.refine_waypoints = 2, h.forecast_waypoints = 2;
  h.zero_init_outputs = false;  // random output layers, so every weight's gradient is nonzero
  s.tracker.pair_displacement = "predicted", s.tracker.residual_score = true;  // the options with the most paths to check
  // The forecast's velocity is off the tape on purpose (Note [Forecast on velocity]), which finite
  // differences would see, so the check runs the paper's form; the "predicted" pair origin keeps
  // its fit (here over 2 positions, the last step's motion) on the tape.
  s.tracker.forecast_velocity_frames = 0;
  s.tracker.forecast_detached_origin = false;  // likewise: the current position enters the forecast on the tape
  s.tracker.track_length = 3, s.tracker.feature_memory = 3, s.tracker.max_sot_frames = 1, s.tracker.identity_gate_m = 5;
  s.grid.x_min = -4, s.grid.y_min = -4, s.grid.cell_x = 1, s.grid.cell_y = 1, s.grid.rows = 8, s.grid.columns = 8;
  for (int64_t t = 0; t < 3; ++t) {
    s.voxels.push_back(random_voxels(4, 32, 32, 0.08, 10 + uint64_t(t)));
    TrackerFrame f;
    f.timestamp_us = t * 100000, f.dt_s = t == 0 ? 0.0 : 0.1;
    const double yaw = 0.05 * double(t);
    f.to_world = Pose2{std::cos(yaw), std::sin(yaw), 0.3 * double(t), 0.1 * double(t)};
    f.ego_vx = 3, f.ego_vy = 1, f.ego_yaw_rate = 0.5;
    s.frames.push_back(f);
    const Pose2 to_ego = f.to_world.inverse();
    std::vector<BoxLabel> labels;
    for (int object = 0; object < 2; ++object) {
      // World position at frame k (the forecast step of 0.5 s is 5 frames).
      auto world = [&](int64_t k) {
        return object == 0 ? std::array<double, 2>{-1.4 + 1.1 * double(k), -1.6 + 0.1 * double(k)} : std::array<double, 2>{1.5, 1.5};
      };
      BoxLabel b;
      const auto e = to_ego.apply(world(t)[0], world(t)[1]);
      b.x = e[0], b.y = e[1], b.width = 1.0, b.length = 2.0, b.yaw = to_ego.apply_yaw(0.0), b.class_index = 0;
      b.instance = 100 + object, b.in_range = true, b.has_points = true, b.num_lidar_pts = 5;
      for (int64_t k = 1; k <= 2; ++k) {
        const auto fe = to_ego.apply(world(t + 5 * k)[0], world(t + 5 * k)[1]);
        b.future.push_back({fe[0], fe[1]});
        b.future_valid.push_back(k == 1 || object == 1 ? 1 : 0);
      }
      labels.push_back(b);
    }
    s.labels.push_back(labels);
  }
  return s;
}

// The spec's score ranking by IoU: every track of the scenario is a true one, so the default
// "true_track" target has no pair in it (tests give it a false track where they check that target).
inline TrackingLossConfig iou_ranking() {
  TrackingLossConfig loss;
  loss.score_target = "iou";
  return loss;
}

// The detections and assignments that make the scenario; the rest is recorded on the first pass.
inline void script(DecisionLog& log) {
  log.script(0, "detections", {0, 2, 2, 0, 5, 5});
  log.script(0, "keep", {0, 1});
  log.script(1, "detections", {0, 2, 3});
  log.script(1, "assignment", {0});
  log.script(1, "keep", {0, 1});
  log.script(2, "detections", {0, 2, 4});
  log.script(2, "assignment", {0});
}

}  // namespace pnp::testing
