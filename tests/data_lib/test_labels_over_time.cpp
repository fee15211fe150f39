// Ground truth over time (Note [Labels over time]): a parked car's box moved from an earlier
// frame of a clip into a later one is its label there, under random augmentations; a label's
// future centres are the object's later labels; futures past the annotations are invalid; time
// steps and ego motion come from the timestamps and poses; the synthetic world annotates only the
// objects some ray hits. Writes a dataset: labelled slow.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "autograd/rng.h"
#include "data/clips.h"
#include "data/pointcloud.h"
#include "data/synth/dataset_writer.h"

using namespace pnp;
namespace fs = std::filesystem;

namespace {

struct RemoveAtExit {
  std::string path;
  ~RemoveAtExit() { fs::remove_all(path); }
};

const std::string& dataset() {
  static const std::string root = [] {
    const std::string r = (fs::temp_directory_path() / ("pnp_labels_time_test_" + std::to_string(::getpid()))).string();
    fs::remove_all(r);
    synth::SynthOptions o;
    o.out = r, o.scenes = 2, o.seed = 13, o.scene_seconds = 5, o.quiet = true;
    synth::write_synthetic_dataset(o);
    return r;
  }();
  static const RemoveAtExit cleanup{root};
  return root;
}

struct Fixture {
  NuScenes ns{dataset(), "v1.0-synth"};
  DatasetIndex index{ns, {0, 1}};
  LoaderConfig config = [] {
    LoaderConfig c;
    c.sweeps.sweeps = c.voxels.sweeps = 1;
    c.labels.classes = {"car", "pedestrian"};
    return c;
  }();
  FrameLoader loader{ns, index, config};
};

const Fixture& fixture() {
  static const Fixture f;
  return f;
}

// Instances whose every annotation has the same translation: parked cars, standing pedestrians.
std::vector<bool> static_instances(const NuScenes& ns) {
  const NuScenesTables& t = ns.tables();
  std::vector<bool> out(t.instance.size(), true);
  std::map<Row, std::array<double, 3>> first;
  for (const SampleAnnotationRow& a : t.sample_annotation) {
    auto [it, inserted] = first.emplace(a.instance, a.translation);
    if (!inserted && it->second != a.translation) out[size_t(a.instance)] = false;
  }
  return out;
}

const BoxLabel* find(const std::vector<BoxLabel>& labels, Row instance) {
  for (const BoxLabel& b : labels)
    if (b.instance == instance) return &b;
  return nullptr;
}

}  // namespace

TEST(LabelsOverTime, AParkedCarMovedFromAnEarlierFrameIsItsLabelThere) {
  const Fixture& f = fixture();
  const std::vector<bool> is_static = static_instances(f.ns);
  AugmentConfig augment;
  Rng rng(21);
  int64_t compared = 0;
  for (int trial = 0; trial < 5; ++trial) {
    Augmentation a = Augmentation::sample(rng, augment);
    if (trial == 4) a.flip = true, a.scale = 1.05, a.rotation = -0.7;  // a flip for sure
    const ClipSpec spec{trial % 2, 3 + trial, 12, a};
    const Clip clip = f.loader.load(spec);
    for (int32_t from = 0; from < 12; from += 5)
      for (int32_t to = from + 1; to < 12; to += 3) {
        const RigidTransform m = clip.transform(from, to);
        for (const BoxLabel& b : clip.frames[size_t(from)].labels) {
          if (!is_static[size_t(b.instance)]) continue;
          const BoxLabel* later = find(clip.frames[size_t(to)].labels, b.instance);
          if (!later) continue;
          const BoxLabel moved = transform_box(b, m);
          EXPECT_NEAR(moved.x, later->x, 1e-6);
          EXPECT_NEAR(moved.y, later->y, 1e-6);
          EXPECT_NEAR(std::remainder(moved.yaw - later->yaw, 2 * M_PI), 0, 1e-6);
          ++compared;
        }
      }
    // The transform composes: from -> to equals from -> mid -> to.
    const RigidTransform direct = clip.transform(0, 11), composed = clip.transform(5, 11) * clip.transform(0, 5);
    EXPECT_LT((direct.rotation - composed.rotation).norm(), 1e-9);
    EXPECT_LT((direct.translation - composed.translation).norm(), 1e-9);
  }
  EXPECT_GT(compared, 100);
}

TEST(LabelsOverTime, FuturesAreTheObjectsLaterLabels) {
  const Fixture& f = fixture();
  Rng rng(22);
  const ClipSpec spec{0, 4, 21, Augmentation::sample(rng, AugmentConfig{})};
  const Clip clip = f.loader.load(spec);
  int64_t compared = 0;
  for (int32_t k = 0; k < 2; ++k) {  // +0.5 s and +1.0 s: 5 and 10 frames later at 10 Hz
    const int32_t ahead = 5 * (k + 1);
    for (int32_t at = 0; at + ahead < 21; at += 3) {
      const RigidTransform back = clip.transform(at + ahead, at);
      for (const BoxLabel& b : clip.frames[size_t(at)].labels) {
        ASSERT_EQ(b.future.size(), 6u);
        const BoxLabel* later = find(clip.frames[size_t(at + ahead)].labels, b.instance);
        if (!later) {  // no label there: the object's annotations end before it
          EXPECT_FALSE(b.future_valid[size_t(k)]);
          continue;
        }
        ASSERT_TRUE(b.future_valid[size_t(k)]);
        const Eigen::Vector3d p = back.apply(Eigen::Vector3d(later->x, later->y, later->z));
        EXPECT_NEAR(b.future[size_t(k)][0], p.x(), 1e-6);
        EXPECT_NEAR(b.future[size_t(k)][1], p.y(), 1e-6);
        ++compared;
      }
    }
  }
  EXPECT_GT(compared, 100);
}

TEST(LabelsOverTime, FuturesPastTheAnnotationsAreInvalid) {
  const Fixture& f = fixture();
  const int32_t frames = int32_t(f.index.scenes[0].frames.size());
  // The scene's last frame: nothing is annotated after it.
  const ClipFrame last = f.loader.load(0, frames - 1, Augmentation{});
  for (const BoxLabel& b : last.labels)
    for (uint8_t v : b.future_valid) EXPECT_FALSE(v);
  // One second before it: at most the first two waypoints (+0.5, +1.0 s) can be valid, and an
  // object annotated to the end has exactly those.
  const ClipFrame before = f.loader.load(0, frames - 11, Augmentation{});
  int64_t to_the_end = 0;
  for (const BoxLabel& b : before.labels) {
    for (size_t k = 2; k < b.future_valid.size(); ++k) EXPECT_FALSE(b.future_valid[k]);
    if (find(last.labels, b.instance)) {
      EXPECT_TRUE(b.future_valid[0] && b.future_valid[1]);
      ++to_the_end;
    }
  }
  EXPECT_GT(to_the_end, 5);
}

TEST(LabelsOverTime, TimeStepsAndEgoMotionComeFromTimestampsAndPoses) {
  const Fixture& f = fixture();
  const NuScenesTables& t = f.ns.tables();
  // The synthetic keyframes are 10 sweeps apart: every 10 Hz step is 0.1 s (nuScenes' are not
  // always; dt_s is read from the timestamps either way).
  const SceneFrames& s = f.index.scenes[1];
  const Clip plain = f.loader.load(ClipSpec{1, 0, 15, {}});
  EXPECT_EQ(plain.frames[0].dt_s, 0.0);
  for (size_t k = 1; k < plain.frames.size(); ++k) {
    const double expected = 1e-6 * double(s.frames[k].timestamp - s.frames[k - 1].timestamp);
    EXPECT_EQ(plain.frames[k].dt_s, expected);
    EXPECT_NEAR(plain.frames[k].dt_s, 0.1, 1e-9);
  }
  // Ego velocity: the pose difference to the previous sweep, in the frame's axes.
  const ClipFrame& fr = plain.frames[7];
  const Row sd = s.sweeps[size_t(fr.frame.sweep)], prev = s.sweeps[size_t(fr.frame.sweep - 1)];
  const RigidTransform a = ego_to_global(f.ns, sd), b = ego_to_global(f.ns, prev);
  const double dt = 1e-6 * double(t.sample_data[size_t(sd)].timestamp - t.sample_data[size_t(prev)].timestamp);
  const Eigen::Vector3d v = a.rotation.transpose() * (a.translation - b.translation) / dt;
  EXPECT_NEAR(fr.ego_vx, v.x(), 1e-9);
  EXPECT_NEAR(fr.ego_vy, v.y(), 1e-9);
  EXPECT_NEAR(fr.ego_yaw_rate, std::remainder(a.yaw() - b.yaw(), 2 * M_PI) / dt, 1e-9);
  EXPECT_GT(std::hypot(v.x(), v.y()), 0.5) << "the ego should be driving in this scene";
  // Augmented: the velocity turns and scales with the augmentation, a flip reverses the turning.
  Augmentation aug;
  aug.scale = 1.04, aug.rotation = 0.6, aug.flip = true, aug.tx = 0.5;
  const Clip flipped = f.loader.load(ClipSpec{1, 0, 15, aug});
  const ClipFrame& g = flipped.frames[7];
  EXPECT_NEAR(std::hypot(g.ego_vx, g.ego_vy), 1.04 * std::hypot(fr.ego_vx, fr.ego_vy), 1e-9);
  EXPECT_NEAR(std::atan2(g.ego_vy, g.ego_vx), std::remainder(0.6 - std::atan2(fr.ego_vy, fr.ego_vx), 2 * M_PI), 1e-9);
  EXPECT_NEAR(g.ego_yaw_rate, -fr.ego_yaw_rate, 1e-12);
}

TEST(LabelsOverTime, TheSyntheticWorldAnnotatesOnlyObjectsSomeRayHits) {
  // Every annotated object has LiDAR returns at a keyframe or, failing that, points of some sweep
  // of the scene inside its box (from its annotations: the box itself for a static object, the
  // interpolated one over its annotated span for a moving one, only near its keyframe for one
  // annotated once), above its lowest 0.25 m (the ground under and around it does not count). Objects no ray ever hits (behind
  // buildings all scene long) are not annotated; a seen object keeps its occluded keyframes.
  const Fixture& f = fixture();
  const NuScenesTables& t = f.ns.tables();
  std::map<Row, std::vector<Row>> annotations;  // instance -> its annotations in time order
  for (Row a = 0; a < Row(t.sample_annotation.size()); ++a) annotations[t.sample_annotation[size_t(a)].instance].push_back(a);
  auto stamp = [&](Row a) { return t.sample[size_t(t.sample_annotation[size_t(a)].sample)].timestamp; };
  int64_t occluded_keyframes = 0, checked_by_sweeps = 0, unverified = 0;
  for (auto& [instance, anns] : annotations) {
    std::sort(anns.begin(), anns.end(), [&](Row a, Row b) { return stamp(a) < stamp(b); });
    int64_t points = 0;
    for (Row a : anns)
      points += t.sample_annotation[size_t(a)].num_lidar_pts, occluded_keyframes += t.sample_annotation[size_t(a)].num_lidar_pts == 0;
    if (points > 0) continue;
    ++checked_by_sweeps;
    const SceneFrames& scene =
        f.index.scenes[t.sample[size_t(t.sample_annotation[size_t(anns[0])].sample)].scene == f.index.scenes[0].scene ? 0 : 1];
    bool seen = false;
    for (int32_t k = 0; k < int32_t(scene.sweeps.size()) && !seen; ++k) {
      const int64_t ts = t.sample_data[size_t(scene.sweeps[size_t(k)])].timestamp;
      // The box at the sweep: the annotation pair around it (or the only one, when static).
      size_t i = 0;
      while (i + 1 < anns.size() && stamp(anns[i + 1]) <= ts) ++i;
      const SampleAnnotationRow& a = t.sample_annotation[size_t(anns[i])];
      const bool single = anns.size() == 1;  // placed only near its one keyframe (it may walk)
      const bool is_static = !single && std::all_of(anns.begin(), anns.end(),
                                                    [&](Row r) { return t.sample_annotation[size_t(r)].translation == a.translation; });
      if (single && std::llabs(ts - stamp(anns[0])) > 100000) continue;
      if (!is_static && !single && (ts < stamp(anns.front()) || ts > stamp(anns.back()))) continue;
      Eigen::Vector3d centre(a.translation[0], a.translation[1], a.translation[2]);
      if (!is_static && i + 1 < anns.size()) {
        const SampleAnnotationRow& n = t.sample_annotation[size_t(anns[i + 1])];
        const double w = double(ts - stamp(anns[i])) / double(stamp(anns[i + 1]) - stamp(anns[i]));
        centre = (1 - w) * centre + w * Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]);
      }
      const RigidTransform box_to_global = RigidTransform::from_pose({centre.x(), centre.y(), centre.z()}, a.rotation);
      const RigidTransform ego_to_box = box_to_global.inverse() * ego_to_global(f.ns, scene.sweeps[size_t(k)]);
      SweepConfig one;
      one.sweeps = 1;
      const SweepCloud cloud = aggregate_sweeps(f.ns, scene.sweeps, k, one);
      for (int64_t p = 0; p < cloud.points.size(0) && !seen; ++p) {
        const float* q = cloud.points.data() + p * 5;
        const Eigen::Vector3d local = ego_to_box.apply(Eigen::Vector3d(q[0], q[1], q[2]));
        seen = std::abs(local.x()) <= a.size[1] / 2 + 0.3 && std::abs(local.y()) <= a.size[0] / 2 + 0.3 &&
               local.z() >= -a.size[2] / 2 + 0.25 && local.z() <= a.size[2] / 2 + 0.3;
      }
    }
    if (!seen && anns.size() == 1) {  // hit elsewhere in the scene, where we cannot place it
      ++unverified;
      continue;
    }
    EXPECT_TRUE(seen) << "instance " << f.ns.token("instance", instance) << " is annotated but no sweep hits it";
  }
  EXPECT_LE(unverified, 2);
  EXPECT_GT(occluded_keyframes, 0) << "fully occluded moments of seen objects must stay annotated";
  std::printf(
      "%lld instances without keyframe returns checked against the sweeps (%lld seen once, not placeable); %lld occluded keyframes kept\n",
      (long long)checked_by_sweeps, (long long)unverified, (long long)occluded_keyframes);
}
