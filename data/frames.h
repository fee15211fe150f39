// Scenes as sequences of LiDAR frames with labels, the view the models train and evaluate on.
//   * the ordered LIDAR_TOP sample_data chain of a scene (keyframes flagged),
//   * frames at a configurable rate (10 Hz = every second 20 Hz sweep; each keyframe is a frame),
//   * labels for every frame in that frame's ego coordinates, interpolated between keyframes by
//     instance (position lerp, shortest-arc yaw), flagged (not dropped) when out of range or
//     without LiDAR points,
//   * multi-sweep clouds: each sweep moved sensor -> ego(t_sweep) -> global -> ego(t_frame),
//     keeping the sweep index (0 = the frame's own sweep) of every point.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "autograd/tensor.h"
#include "data/devkit_names.h"
#include "data/nuscenes.h"
#include "data/pointcloud.h"

namespace pnp {

struct FrameConfig {
  std::string channel = "LIDAR_TOP";
  double frame_rate_hz = 10;  // frames are every round(lidar rate / frame rate)-th sweep, restarting at each keyframe
};

struct Frame {
  int32_t sweep = 0;        // index into SceneFrames::sweeps
  Row sample_data = kNone;  // the frame's own sweep
  int64_t timestamp = 0;    // microseconds
  bool is_keyframe = false;
  Row sample = kNone;                            // the keyframe's sample (kNone between keyframes)
  Row prev_sample = kNone, next_sample = kNone;  // the keyframes around the frame (both = sample at a keyframe)
  double alpha = 0;                              // (t - t_prev) / (t_next - t_prev): where the frame lies between them
};

struct SceneFrames {
  Row scene = kNone;
  std::string name;
  std::vector<Row> sweeps;    // the scene's sample_data chain of the channel, in time order
  std::vector<Frame> frames;  // from the first keyframe to the last
  double lidar_rate_hz = 0;   // measured from the chain (median interval)
};

SceneFrames scene_frames(const NuScenes& ns, Row scene, const FrameConfig& config = {});

struct LabelConfig {
  std::vector<std::string> classes = {"car"};               // class index = position here; others get class -1
  double x_min = -50, x_max = 50, y_min = -50, y_max = 50;  // the in_range flag
  double future_horizon_s = 3.0, future_step_s = 0.5;       // BoxLabel::future: +0.5 ... +3.0 s, 6 waypoints
  int64_t future_waypoints() const;                         // round(horizon / step)
};

struct BoxLabel {
  double x = 0, y = 0, z = 0;  // centre in the frame's ego coordinates, metres
  double width = 0, length = 0, height = 0;
  double yaw = 0;         // heading in the ego frame, radians, in (-pi, pi]
  double vx = 0, vy = 0;  // velocity in the ego frame's axes, m/s (NaN when has_velocity is false)
  bool has_velocity = false;
  int32_t class_index = -1;  // into LabelConfig::classes, -1 = not a configured class
  Row category = kNone, instance = kNone;
  Row annotation = kNone;     // the annotation at a keyframe; the earlier one of the pair between keyframes
  int32_t num_lidar_pts = 0;  // at keyframes; between them, the nearer keyframe's
  int32_t visibility = 0;     // 1..4 (the visibility token's level index), 0 when unknown
  bool interpolated = false;
  bool in_range = false;    // centre inside the LabelConfig range
  bool has_points = false;  // num_lidar_pts > 0
  // The object's centre at +step, +2 step, ... +horizon seconds from the frame (Note [Labels over
  // time]): from its annotations ahead, interpolated, in this frame's ego coordinates (augmented
  // like the box). future_valid[k] is 0 where the object is not annotated that far ahead (the
  // scene ends, or its annotations do).
  std::vector<std::array<double, 2>> future;  // [waypoints] x, y
  std::vector<uint8_t> future_valid;          // [waypoints]
};

// The labels of one frame, sorted by instance row (an object's identity over its scene). Between
// keyframes only instances annotated at both keyframes are present (as the devkit interpolates
// tracks).
//
// Note [Labels over time]
//   * Identity: BoxLabel::instance, the nuScenes instance (one object within one scene).
//   * Futures are read from the annotations alone (no points of later frames are loaded): the
//     centre at t + k step is the linear interpolation of the instance's two annotations around
//     that time (sample timestamps), moved into the frame's ego coordinates; past the instance's
//     last annotation it is invalid.
//   * Time: frames are every stride-th sweep restarting at each keyframe, so their spacing is not
//     constant when keyframes are not a whole number of strides apart; everything over time
//     (finite differences, search radii, forecast times) uses the real timestamps (ClipFrame::dt_s),
//     never a nominal 0.1 s.
std::vector<BoxLabel> frame_labels(const NuScenes& ns, const Frame& frame, const LabelConfig& config = {});

// nuScenes' velocity of an annotation (the devkit's box_velocity): centre difference over the
// neighbouring annotations of the instance, NaN when there is none or they are too far apart.
Eigen::Vector3d annotation_velocity(const NuScenes& ns, Row annotation, double max_time_diff_s = 1.5);

// The pose of a sample_data's ego vehicle and sensor (sensor -> global = ego_to_global * sensor_to_ego).
RigidTransform ego_to_global(const NuScenes& ns, Row sample_data);
RigidTransform sensor_to_ego(const NuScenes& ns, Row sample_data);

struct SweepConfig {
  int sweeps = 10;              // the frame's sweep + 9 earlier ones (0.5 s at 20 Hz)
  double max_lag_s = 0.6;       // earlier sweeps further back than this are not used (gaps in the chain)
  double min_distance_m = 1.0;  // drop points closer than this to the sensor (xy), 0 keeps all
};

struct SweepCloud {
  Tensor<float> points;       // [N, 5] x, y, z in ego(t_frame), intensity, ring
  IndexTensor sweep;          // [N] 0 = the frame's own sweep, 1 = the one before, ...
  std::vector<double> lag_s;  // [sweeps found] t_frame - t_sweep
};

// Aggregates the sweeps ending at `sweeps[index]` of a chain. A missing or corrupt file throws
// naming the path and the sample_data token.
SweepCloud aggregate_sweeps(const NuScenes& ns, const std::vector<Row>& sweeps, int32_t index, const SweepConfig& config = {});

}  // namespace pnp
