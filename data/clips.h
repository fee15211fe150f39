// Clips: what training and evaluation consume. A clip is L consecutive frames of one scene, each
// with its BEV voxels, labels and pose; one augmentation is drawn per clip and applied to all
// its frames and labels alike, so motion through the clip stays consistent.
//   * ClipSampler: random clips of L frames from the training scenes; clip i depends only on
//     (seed, i), so a resumed run sees the same clips as an uninterrupted one.
//   * sequential_clips: whole scenes in order, for evaluation.
//   * FrameLoader: builds a frame from the raw .pcd.bin sweeps or from an HDF5 frame cache
//     (`pnp_data prepare`), which stores the aggregated, ego-motion-compensated points (x, y, z
//     as float32 and the sweep index as uint8: 13 bytes a point, ~4 MB a 10-sweep frame).
//   * BackgroundLoader: builds the next clips on a worker thread so training never waits.
#pragma once

#include <array>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include "autograd/rng.h"
#include "data/frames.h"
#include "data/voxelize.h"

namespace pnp {

struct AugmentConfig {
  bool enabled = true;
  std::array<double, 2> scale{0.95, 1.05};  // [0.95 - 1.05], all three axes
  double translate_xy_m = 1.0, translate_z_m = 0.2;
  double rotate_deg = 45;
  bool flip = true;  // mirror y with probability 1/2
};

// p -> scale * R(rotation) * F p + t, F = diag(1, -1, 1) when flip. Applied in the ego frame.
struct Augmentation {
  double scale = 1, rotation = 0, tx = 0, ty = 0, tz = 0;
  bool flip = false;
  static Augmentation sample(Rng& rng, const AugmentConfig& config);  // identity when !enabled
  bool is_identity() const { return scale == 1 && rotation == 0 && tx == 0 && ty == 0 && tz == 0 && !flip; }
  void apply_points(Tensor<float>& points) const;  // [N, >= 3] x, y, z in place
  void apply_box(BoxLabel& box) const;             // centre, yaw, size, velocity, future centres
  // A M A^-1: the rigid motion M of the ego frames (frame tau -> frame t) seen in augmented
  // coordinates. Rigid even under scale and flip: the scale cancels, and a flip conjugates a
  // rotation into a rotation.
  RigidTransform conjugate(const RigidTransform& m) const;
};

// The scenes of a split with their frames.
struct DatasetIndex {
  std::vector<SceneFrames> scenes;
  DatasetIndex(const NuScenes& ns, const std::vector<Row>& scene_rows, const FrameConfig& config = {});
  int64_t frame_count() const;
};

struct ClipSpec {
  int32_t scene = 0;  // into DatasetIndex::scenes
  int32_t start = 0;  // first frame
  int32_t length = 1;
  Augmentation augmentation;
};

class ClipSampler {
 public:
  ClipSampler(const DatasetIndex& index, int32_t length, uint64_t seed, const AugmentConfig& augment);
  ClipSpec spec(int64_t clip_index) const;  // uniform over all (scene, start) pairs
  int64_t start_count() const { return int64_t(starts_.size()); }

 private:
  int32_t length_;
  uint64_t seed_;
  AugmentConfig augment_;
  std::vector<std::pair<int32_t, int32_t>> starts_;  // (scene, first frame)
};

// Every scene as one clip, in order, without augmentation.
std::vector<ClipSpec> sequential_clips(const DatasetIndex& index);

struct ClipFrame {
  int32_t scene = 0, frame_index = 0;
  Frame frame;
  OccupiedVoxels voxels;
  std::vector<BoxLabel> labels;  // augmented like the points
  RigidTransform ego_to_global;  // of the frame (not augmented)
  int64_t points = 0;
  double dt_s = 0;  // seconds since the scene's previous frame, from timestamps (0 at its first frame)
  // The ego's motion at the frame, in its augmented axes (Note [Labels over time]): velocity from
  // the poses of the frame's sweep and the sweep before it (the one after it at a chain's start),
  // m/s, and yaw rate, rad/s.
  double ego_vx = 0, ego_vy = 0, ego_yaw_rate = 0;
};

struct Clip {
  ClipSpec spec;
  std::vector<ClipFrame> frames;
  // Augmented coordinates of frame `from` -> those of frame `to` (indices into frames): the ego
  // motion between them with the clip's augmentation, so a parked car's box of `from` moved by it
  // is its box in `to`.
  RigidTransform transform(int32_t from, int32_t to) const;
};

// A box moved by a rigid transform of the ego plane (centre, heading, velocity, future centres).
BoxLabel transform_box(const BoxLabel& box, const RigidTransform& m);

struct LoaderConfig {
  SweepConfig sweeps;
  LabelConfig labels;
  VoxelGridConfig voxels;
  std::string cache_path;  // "" = read the raw sweeps
};

class FrameCache;

class FrameLoader {
 public:
  FrameLoader(const NuScenes& ns, const DatasetIndex& index, const LoaderConfig& config);
  ~FrameLoader();
  // The frame's aggregated points [N, 3] (x, y, z in ego(t_frame); the occupancy input needs no
  // intensity) and their sweep indices [N].
  void points(int32_t scene, int32_t frame, Tensor<float>& points, IndexTensor& sweep) const;
  ClipFrame load(int32_t scene, int32_t frame, const Augmentation& augmentation) const;
  Clip load(const ClipSpec& spec) const;
  const DatasetIndex& index() const { return index_; }

 private:
  void set_ego_motion(const SceneFrames& scene, ClipFrame& frame, const Augmentation& augmentation) const;
  const NuScenes& ns_;
  const DatasetIndex& index_;
  LoaderConfig config_;
  std::unique_ptr<FrameCache> cache_;
};

// Writes the frame cache for every frame of `index` (the `pnp_data prepare` command).
void write_frame_cache(const NuScenes& ns, const DatasetIndex& index, const SweepConfig& sweeps, const std::string& path,
                       bool quiet = false);

// Builds clip specs(i) for i in [0, count) on a worker thread, keeping up to `depth` ready.
class BackgroundLoader {
 public:
  BackgroundLoader(const FrameLoader& loader, std::function<ClipSpec(int64_t)> specs, int64_t count, int depth = 2);
  ~BackgroundLoader();
  std::optional<Clip> next();                            // nullopt after the last clip; rethrows a worker's error
  double wait_seconds() const { return wait_seconds_; }  // time next() spent waiting

 private:
  void run();
  const FrameLoader& loader_;
  std::function<ClipSpec(int64_t)> specs_;
  int64_t count_, produced_ = 0, consumed_ = 0;
  int depth_;
  std::deque<Clip> ready_;
  std::exception_ptr error_;
  bool stop_ = false;
  double wait_seconds_ = 0;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::thread worker_;
};

}  // namespace pnp
