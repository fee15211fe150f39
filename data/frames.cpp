// Frames, labels and multi-sweep clouds of a scene; see frames.h.
#include "data/frames.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "autograd/error.h"

namespace pnp {

namespace {

const double kPi = 3.14159265358979323846;

double wrap_angle(double a) {
  a = std::remainder(a, 2 * kPi);  // (-pi, pi]
  return a <= -kPi ? a + 2 * kPi : a;
}

double quaternion_yaw(const std::array<double, 4>& q) { return RigidTransform::from_pose({0, 0, 0}, q).yaw(); }

}  // namespace

RigidTransform ego_to_global(const NuScenes& ns, Row sample_data) {
  const Pose& p = ns.tables().ego_pose[size_t(ns.tables().sample_data[size_t(sample_data)].ego_pose)].pose;
  return RigidTransform::from_pose(p.translation, p.rotation);
}

RigidTransform sensor_to_ego(const NuScenes& ns, Row sample_data) {
  const Pose& p = ns.tables().calibrated_sensor[size_t(ns.tables().sample_data[size_t(sample_data)].calibrated_sensor)].pose;
  return RigidTransform::from_pose(p.translation, p.rotation);
}

SceneFrames scene_frames(const NuScenes& ns, Row scene, const FrameConfig& config) {
  PNP_CHECK(config.frame_rate_hz > 0, "FrameConfig: frame_rate_hz must be > 0, got ", config.frame_rate_hz);
  const NuScenesTables& t = ns.tables();
  SceneFrames out;
  out.scene = scene;
  out.name = t.scene[size_t(scene)].name;
  const std::vector<Row> samples = ns.scene_samples(scene);
  PNP_CHECK(!samples.empty(), "scene '", out.name, "' has no samples");
  const Row first = ns.keyframe_of(samples.front(), config.channel);
  PNP_CHECK(first != kNone, "scene '", out.name, "': its first sample ", ns.token("sample", samples.front()), " has no ", config.channel,
            " keyframe");
  auto in_scene = [&](Row sd) { return sd != kNone && t.sample[size_t(t.sample_data[size_t(sd)].sample)].scene == scene; };
  Row start = first;
  const size_t limit = t.sample_data.size();
  for (size_t steps = 0; in_scene(t.sample_data[size_t(start)].prev); ++steps) {
    PNP_CHECK(steps < limit, "scene '", out.name, "': the ", config.channel, " sample_data chain loops (check with pnp_data check)");
    start = t.sample_data[size_t(start)].prev;
  }
  for (Row sd = start; in_scene(sd); sd = t.sample_data[size_t(sd)].next) {
    PNP_CHECK(out.sweeps.size() < limit, "scene '", out.name, "': the ", config.channel, " sample_data chain loops");
    out.sweeps.push_back(sd);
  }

  std::vector<int64_t> intervals;
  for (size_t i = 1; i < out.sweeps.size(); ++i)
    intervals.push_back(t.sample_data[size_t(out.sweeps[i])].timestamp - t.sample_data[size_t(out.sweeps[i - 1])].timestamp);
  int stride = 1;
  if (!intervals.empty()) {
    std::nth_element(intervals.begin(), intervals.begin() + intervals.size() / 2, intervals.end());
    const double median_s = double(intervals[intervals.size() / 2]) * 1e-6;
    out.lidar_rate_hz = median_s > 0 ? 1.0 / median_s : 0;
    if (out.lidar_rate_hz > 0) stride = std::max(1, int(std::lround(out.lidar_rate_hz / config.frame_rate_hz)));
  }

  // Keyframes of the chain, then frames: every keyframe and every stride-th sweep after it.
  std::vector<int32_t> keys;
  for (int32_t i = 0; i < int32_t(out.sweeps.size()); ++i)
    if (t.sample_data[size_t(out.sweeps[size_t(i)])].is_key_frame) keys.push_back(i);
  for (size_t k = 0; k < keys.size(); ++k) {
    const int32_t a = keys[k];
    const Row sample_a = t.sample_data[size_t(out.sweeps[size_t(a)])].sample;
    const bool last = k + 1 == keys.size();
    const int32_t b = last ? a + 1 : keys[k + 1];
    const Row sample_b = last ? sample_a : t.sample_data[size_t(out.sweeps[size_t(b)])].sample;
    const int64_t ta = t.sample[size_t(sample_a)].timestamp, tb = t.sample[size_t(sample_b)].timestamp;
    for (int32_t i = a; i < b; i += stride) {
      Frame f;
      f.sweep = i;
      f.sample_data = out.sweeps[size_t(i)];
      f.timestamp = t.sample_data[size_t(f.sample_data)].timestamp;
      f.is_keyframe = i == a;
      f.sample = f.is_keyframe ? sample_a : kNone;
      f.prev_sample = sample_a;
      f.next_sample = f.is_keyframe ? sample_a : sample_b;
      f.alpha = f.is_keyframe || tb == ta ? 0.0 : std::clamp(double(f.timestamp - ta) / double(tb - ta), 0.0, 1.0);
      out.frames.push_back(f);
    }
  }
  return out;
}

Eigen::Vector3d annotation_velocity(const NuScenes& ns, Row annotation, double max_time_diff_s) {
  const auto& anns = ns.tables().sample_annotation;
  const SampleAnnotationRow& cur = anns[size_t(annotation)];
  const bool has_prev = cur.prev != kNone, has_next = cur.next != kNone;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (!has_prev && !has_next) return {nan, nan, nan};
  const SampleAnnotationRow& first = has_prev ? anns[size_t(cur.prev)] : cur;
  const SampleAnnotationRow& last = has_next ? anns[size_t(cur.next)] : cur;
  const double dt = 1e-6 * double(ns.tables().sample[size_t(last.sample)].timestamp - ns.tables().sample[size_t(first.sample)].timestamp);
  if (has_prev && has_next) max_time_diff_s *= 2;
  if (dt > max_time_diff_s || dt <= 0) return {nan, nan, nan};
  return Eigen::Vector3d(last.translation[0] - first.translation[0], last.translation[1] - first.translation[1],
                         last.translation[2] - first.translation[2]) /
         dt;
}

int64_t LabelConfig::future_waypoints() const {
  PNP_CHECK(future_step_s > 0 && future_horizon_s >= 0, "LabelConfig: the future step must be > 0 and the horizon >= 0");
  return int64_t(std::lround(future_horizon_s / future_step_s));
}

namespace {

// The instance's centre (global) at `t_us` from its annotation chain, starting at annotation
// `from` (annotated at or before t_us); false past its last annotation.
bool centre_at(const NuScenesTables& t, Row from, int64_t t_us, Eigen::Vector3d& centre) {
  Row cur = from;
  auto stamp = [&](Row a) { return t.sample[size_t(t.sample_annotation[size_t(a)].sample)].timestamp; };
  while (t.sample_annotation[size_t(cur)].next != kNone && stamp(t.sample_annotation[size_t(cur)].next) <= t_us)
    cur = t.sample_annotation[size_t(cur)].next;
  const SampleAnnotationRow& a = t.sample_annotation[size_t(cur)];
  const Eigen::Vector3d pa(a.translation[0], a.translation[1], a.translation[2]);
  if (stamp(cur) == t_us) return centre = pa, true;
  if (a.next == kNone || stamp(cur) > t_us) return false;
  const SampleAnnotationRow& n = t.sample_annotation[size_t(a.next)];
  const double w = double(t_us - stamp(cur)) / double(stamp(a.next) - stamp(cur));
  centre = (1 - w) * pa + w * Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]);
  return true;
}

}  // namespace

std::vector<BoxLabel> frame_labels(const NuScenes& ns, const Frame& frame, const LabelConfig& config) {
  const NuScenesTables& t = ns.tables();
  const RigidTransform global_to_ego = ego_to_global(ns, frame.sample_data).inverse();
  const double ego_yaw = global_to_ego.inverse().yaw();
  const int64_t waypoints = config.future_waypoints();
  std::vector<BoxLabel> out;

  auto make = [&](const SampleAnnotationRow& a, Row ann_row) {
    BoxLabel b;
    b.category = t.instance[size_t(a.instance)].category;
    b.instance = a.instance;
    b.annotation = ann_row;
    const std::string name = detection_name(t.category[size_t(b.category)].name);
    for (size_t c = 0; c < config.classes.size(); ++c)
      if (config.classes[c] == name) b.class_index = int32_t(c);
    b.width = a.size[0];
    b.length = a.size[1];
    b.height = a.size[2];
    b.num_lidar_pts = a.num_lidar_pts;
    b.visibility = 0;  // unknown unless the token is one of nuScenes' "1".."4"
    const std::string level = a.visibility == kNone ? std::string() : ns.token("visibility", a.visibility);
    if (level.size() == 1 && level[0] >= '1' && level[0] <= '4') b.visibility = level[0] - '0';
    return b;
  };
  auto finish = [&](BoxLabel& b, const Eigen::Vector3d& centre_global, double yaw_global, const Eigen::Vector3d& velocity_global) {
    const Eigen::Vector3d c = global_to_ego.apply(centre_global);
    b.x = c.x();
    b.y = c.y();
    b.z = c.z();
    b.yaw = wrap_angle(yaw_global - ego_yaw);
    b.has_velocity = velocity_global.allFinite();
    const Eigen::Vector3d v = global_to_ego.rotation * velocity_global;
    b.vx = v.x();
    b.vy = v.y();
    b.in_range = b.x >= config.x_min && b.x < config.x_max && b.y >= config.y_min && b.y < config.y_max;
    b.has_points = b.num_lidar_pts > 0;
    b.future.assign(size_t(waypoints), {0.0, 0.0});
    b.future_valid.assign(size_t(waypoints), 0);
    for (int64_t k = 0; k < waypoints; ++k) {
      Eigen::Vector3d centre;
      const int64_t t_us = frame.timestamp + std::llround(double(k + 1) * config.future_step_s * 1e6);
      if (!centre_at(t, b.annotation, t_us, centre)) continue;
      const Eigen::Vector3d local = global_to_ego.apply(centre);
      b.future[size_t(k)] = {local.x(), local.y()};
      b.future_valid[size_t(k)] = 1;
    }
    out.push_back(b);
  };

  if (frame.is_keyframe) {
    for (Row r : ns.sample_annotations(frame.sample)) {
      const SampleAnnotationRow& a = t.sample_annotation[size_t(r)];
      BoxLabel b = make(a, r);
      finish(b, Eigen::Vector3d(a.translation[0], a.translation[1], a.translation[2]), quaternion_yaw(a.rotation),
             annotation_velocity(ns, r));
    }
  } else {
    const double w = frame.alpha;
    for (Row r : ns.sample_annotations(frame.prev_sample)) {
      const SampleAnnotationRow& a = t.sample_annotation[size_t(r)];
      if (a.next == kNone || t.sample_annotation[size_t(a.next)].sample != frame.next_sample) continue;
      const SampleAnnotationRow& n = t.sample_annotation[size_t(a.next)];
      BoxLabel b = make(w <= 0.5 ? a : n, r);
      b.annotation = r;
      b.interpolated = true;
      for (int k = 0; k < 3; ++k) {
        const double size_k = (1 - w) * a.size[size_t(k)] + w * n.size[size_t(k)];
        (k == 0 ? b.width : k == 1 ? b.length : b.height) = size_k;
      }
      const Eigen::Vector3d pa(a.translation[0], a.translation[1], a.translation[2]);
      const Eigen::Vector3d pn(n.translation[0], n.translation[1], n.translation[2]);
      const double ya = quaternion_yaw(a.rotation), yn = quaternion_yaw(n.rotation);
      const double yaw = ya + w * wrap_angle(yn - ya);
      const Eigen::Vector3d va = annotation_velocity(ns, r), vn = annotation_velocity(ns, a.next);
      finish(b, (1 - w) * pa + w * pn, yaw, (1 - w) * va + w * vn);
    }
  }
  std::sort(out.begin(), out.end(), [](const BoxLabel& a, const BoxLabel& b) { return a.instance < b.instance; });
  return out;
}

SweepCloud aggregate_sweeps(const NuScenes& ns, const std::vector<Row>& sweeps, int32_t index, const SweepConfig& config) {
  PNP_CHECK(index >= 0 && index < int32_t(sweeps.size()), "aggregate_sweeps: index ", index, " outside the chain of ", sweeps.size());
  PNP_CHECK(config.sweeps >= 1, "SweepConfig: sweeps must be >= 1, got ", config.sweeps);
  const NuScenesTables& t = ns.tables();
  const Row frame_sd = sweeps[size_t(index)];
  const int64_t t_frame = t.sample_data[size_t(frame_sd)].timestamp;
  const RigidTransform global_to_frame_ego = ego_to_global(ns, frame_sd).inverse();

  std::vector<PointCloud> clouds;
  SweepCloud out;
  for (int k = 0; k < config.sweeps && index - k >= 0; ++k) {
    const Row sd = sweeps[size_t(index - k)];
    const double lag = 1e-6 * double(t_frame - t.sample_data[size_t(sd)].timestamp);
    if (lag > config.max_lag_s) break;
    PointCloud cloud;
    try {
      cloud = read_pcd_bin(ns.path_of(sd));
    } catch (const Error& e) {
      throw Error(detail::concat(e.what(), " [sample_data token ", ns.token("sample_data", sd), "]"));
    }
    if (config.min_distance_m > 0) cloud = remove_close(cloud, config.min_distance_m);
    (global_to_frame_ego * ego_to_global(ns, sd) * sensor_to_ego(ns, sd)).apply_to(cloud);
    clouds.push_back(std::move(cloud));
    out.lag_s.push_back(lag);
  }
  int64_t total = 0;
  for (const PointCloud& c : clouds) total += c.size();
  out.points = Tensor<float>::empty({total, 5});
  out.sweep = IndexTensor::empty({total});
  int64_t at = 0;
  for (size_t k = 0; k < clouds.size(); ++k) {
    const int64_t n = clouds[k].size();
    if (n > 0) std::copy(clouds[k].points.data(), clouds[k].points.data() + n * 5, out.points.data() + at * 5);
    std::fill(out.sweep.data() + at, out.sweep.data() + at + n, int64_t(k));
    at += n;
  }
  return out;
}

}  // namespace pnp
