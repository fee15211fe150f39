// The synthetic dataset read back through the nuScenes reader: exact boxes at every keyframe,
// interpolated labels between them, ego-motion compensation of a static point, splits, the
// whole-dataset check, and corrupted copies that must each stop with their own message.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "autograd/error.h"
#include "common/errors.h"
#include "data/check.h"
#include "data/clips.h"
#include "data/frames.h"
#include "data/nuscenes.h"
#include "data/splits.h"
#include "data/synth/dataset_writer.h"
#include "data/voxelize.h"

using namespace pnp;
using pnp::testing::error_of;
namespace fs = std::filesystem;

namespace {

// Removes a generated dataset when the test process ends.
struct RemoveAtExit {
  std::string path;
  ~RemoveAtExit() { fs::remove_all(path); }
};

const std::string kVersion = "v1.0-synth";

// One small dataset (2 scenes of 4 s) shared by the tests of this file.
struct Generated {
  std::string root;
  synth::SynthResult result;
};

const Generated& generated() {
  static const Generated g = [] {
    Generated out;
    out.root = (fs::temp_directory_path() / ("pnp_synth_test_" + std::to_string(::getpid()))).string();
    fs::remove_all(out.root);
    synth::SynthOptions o;
    o.out = out.root;
    o.scenes = 2;
    o.seed = 7;
    o.scene_seconds = 4;
    o.quiet = true;
    out.result = synth::write_synthetic_dataset(o);
    return out;
  }();
  static const RemoveAtExit cleanup{g.root};
  return g;
}

std::string copy_dataset(const std::string& name) {
  const std::string dst = generated().root + "_" + name;
  fs::remove_all(dst);
  fs::copy(generated().root, dst, fs::copy_options::recursive);
  return dst;
}

bool contains(const std::string& s, const std::string& needle) { return s.find(needle) != std::string::npos; }

double yaw_of(const std::array<double, 4>& q) { return RigidTransform::from_pose({0, 0, 0}, q).yaw(); }

}  // namespace

TEST(SynthDataset, ReaderGivesBackTheGeneratedBoxesExactly) {
  const Generated& g = generated();
  const NuScenes ns(g.root, kVersion);
  const NuScenesTables& t = ns.tables();
  EXPECT_EQ(t.scene.size(), 2u);
  EXPECT_EQ(int64_t(t.sample.size()), g.result.samples);
  EXPECT_EQ(int64_t(t.sample_data.size()), g.result.sample_data);
  ASSERT_EQ(t.sample_annotation.size(), g.result.boxes.size());
  ASSERT_GT(g.result.boxes.size(), 50u);
  for (const synth::SynthBox& b : g.result.boxes) {
    const Row r = ns.find("sample_annotation", b.token);
    ASSERT_NE(r, kNone) << b.token;
    const SampleAnnotationRow& a = t.sample_annotation[size_t(r)];
    EXPECT_EQ(a.translation, b.translation);  // exact: JSON doubles round-trip
    EXPECT_EQ(a.size, b.size);
    EXPECT_EQ(a.rotation, b.rotation);
    EXPECT_EQ(a.num_lidar_pts, b.num_lidar_pts);
    EXPECT_EQ(ns.token("sample", a.sample), b.sample_token);
    EXPECT_EQ(ns.token("instance", a.instance), b.instance_token);
    EXPECT_EQ(ns.token("visibility", a.visibility), b.visibility);
    EXPECT_EQ(t.category[size_t(t.instance[size_t(a.instance)].category)].name, b.category);
    ASSERT_EQ(a.attribute_count, 1);
    EXPECT_EQ(t.attribute[size_t(a.attributes[0])].name, b.attribute);
  }
  // Both categories and every attribute the world produces are present.
  std::map<std::string, int> attributes;
  for (const synth::SynthBox& b : g.result.boxes) ++attributes[b.attribute];
  for (const char* name : {"vehicle.moving", "vehicle.parked", "pedestrian.moving"}) EXPECT_GT(attributes[name], 0) << name;
}

TEST(SynthDataset, SceneStructureMatchesNuScenes) {
  const NuScenes ns(generated().root, kVersion);
  const NuScenesTables& t = ns.tables();
  for (Row s = 0; s < Row(t.scene.size()); ++s) {
    const SceneFrames f = scene_frames(ns, s);
    EXPECT_EQ(f.sweeps.size(), 80u);  // 4 s at 20 Hz
    EXPECT_NEAR(f.lidar_rate_hz, 20.0, 1e-9);
    const std::vector<Row> samples = ns.scene_samples(s);
    EXPECT_EQ(int32_t(samples.size()), t.scene[size_t(s)].nbr_samples);
    // Frames at 10 Hz from the first keyframe to the last, every keyframe among them.
    int keyframes = 0;
    for (size_t i = 0; i < f.frames.size(); ++i) {
      if (i > 0) {
        EXPECT_EQ(f.frames[i].timestamp - f.frames[i - 1].timestamp, 100000);
      }
      keyframes += f.frames[i].is_keyframe;
    }
    EXPECT_EQ(keyframes, int(samples.size()));
    EXPECT_EQ(f.frames.front().sample, samples.front());
    EXPECT_EQ(f.frames.back().sample, samples.back());
    EXPECT_EQ(f.frames.size(), (samples.size() - 1) * 5 + 1);
    // The keyframe sweep is the sample's LIDAR_TOP keyframe; the first keyframe has 9 earlier sweeps.
    EXPECT_EQ(f.frames.front().sample_data, ns.keyframe_of(samples.front(), "LIDAR_TOP"));
    EXPECT_EQ(f.frames.front().sweep, 9);
  }
}

TEST(SynthDataset, KeyframeLabelsAreTheAnnotationsInEgoCoordinates) {
  const NuScenes ns(generated().root, kVersion);
  const SceneFrames f = scene_frames(ns, 0);
  const Frame& key = f.frames[5];
  ASSERT_TRUE(key.is_keyframe);
  const RigidTransform ego = ego_to_global(ns, key.sample_data);
  const std::vector<BoxLabel> labels = frame_labels(ns, key);
  ASSERT_EQ(labels.size(), ns.sample_annotations(key.sample).size());
  for (const BoxLabel& b : labels) {
    const SampleAnnotationRow& a = ns.tables().sample_annotation[size_t(b.annotation)];
    const Eigen::Vector3d g = ego.apply(Eigen::Vector3d(b.x, b.y, b.z));
    EXPECT_NEAR(g.x(), a.translation[0], 1e-9);
    EXPECT_NEAR(g.y(), a.translation[1], 1e-9);
    EXPECT_NEAR(g.z(), a.translation[2], 1e-9);
    EXPECT_NEAR(std::remainder(b.yaw + ego.yaw() - yaw_of(a.rotation), 2 * M_PI), 0, 1e-9);
    EXPECT_EQ(b.width, a.size[0]);
    EXPECT_EQ(b.class_index, ns.tables().category[size_t(b.category)].name == "vehicle.car" ? 0 : -1);
    EXPECT_EQ(b.has_points, a.num_lidar_pts > 0);
    EXPECT_FALSE(b.interpolated);
  }
}

TEST(SynthDataset, LabelsBetweenKeyframesAreInterpolated) {
  const NuScenes ns(generated().root, kVersion);
  const SceneFrames f = scene_frames(ns, 0);
  const Frame& mid = f.frames[7];  // between keyframes 5 and 10, alpha 0.4
  ASSERT_FALSE(mid.is_keyframe);
  EXPECT_NEAR(mid.alpha, 0.4, 1e-12);
  const RigidTransform ego = ego_to_global(ns, mid.sample_data);
  const std::vector<BoxLabel> labels = frame_labels(ns, mid);
  ASSERT_GT(labels.size(), 10u);
  int moving = 0;
  for (const BoxLabel& b : labels) {
    EXPECT_TRUE(b.interpolated);
    const SampleAnnotationRow& a = ns.tables().sample_annotation[size_t(b.annotation)];
    const SampleAnnotationRow& n = ns.tables().sample_annotation[size_t(a.next)];
    EXPECT_EQ(a.sample, mid.prev_sample);
    EXPECT_EQ(n.sample, mid.next_sample);
    const Eigen::Vector3d g = ego.apply(Eigen::Vector3d(b.x, b.y, b.z));
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(g[k], 0.6 * a.translation[size_t(k)] + 0.4 * n.translation[size_t(k)], 1e-9);
    const double ya = yaw_of(a.rotation), yn = yaw_of(n.rotation);
    const double expected = ya + 0.4 * std::remainder(yn - ya, 2 * M_PI);
    EXPECT_NEAR(std::remainder(b.yaw + ego.yaw() - expected, 2 * M_PI), 0, 1e-9);
    moving += std::hypot(n.translation[0] - a.translation[0], n.translation[1] - a.translation[1]) > 1.0;
  }
  EXPECT_GT(moving, 0);
}

TEST(SynthDataset, StaticWorldPointLandsInOneVoxelInEverySweep) {
  // Replace the sweeps of one frame's window by a single point: one fixed global position
  // written in each sweep's own sensor frame (poses from the generated tables). After
  // aggregation every sweep's copy must fall into the same BEV cell and height bin.
  const std::string root = copy_dataset("static_point");
  const NuScenes ns(root, kVersion);
  const SceneFrames f = scene_frames(ns, 0);
  const Frame& frame = f.frames[6];
  const Eigen::Vector3d world = ego_to_global(ns, frame.sample_data).apply(Eigen::Vector3d(12.3, -7.9, 1.1));
  for (int k = 0; k < 10; ++k) {
    const Row sd = f.sweeps[size_t(frame.sweep - k)];
    const Eigen::Vector3d p = (ego_to_global(ns, sd) * sensor_to_ego(ns, sd)).inverse().apply(world);
    const float values[5] = {float(p.x()), float(p.y()), float(p.z()), 10.f, 3.f};
    std::ofstream(ns.path_of(sd), std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(values), sizeof values);
  }
  const SweepCloud cloud = aggregate_sweeps(ns, f.sweeps, frame.sweep);
  ASSERT_EQ(cloud.points.size(0), 10);
  for (int k = 0; k < 10; ++k) EXPECT_EQ(cloud.sweep.data()[k], k);
  // The ego moved between the sweeps, so the raw sensor coordinates differ by metres...
  const Row first = f.sweeps[size_t(frame.sweep)], last = f.sweeps[size_t(frame.sweep - 9)];
  EXPECT_GT((ego_to_global(ns, first).translation - ego_to_global(ns, last).translation).norm(), 1.0);
  // ...but after compensation the point is where it was put, to float precision.
  for (int k = 0; k < 10; ++k) {
    EXPECT_NEAR(cloud.points.data()[k * 5], 12.3, 1e-4);
    EXPECT_NEAR(cloud.points.data()[k * 5 + 1], -7.9, 1e-4);
    EXPECT_NEAR(cloud.points.data()[k * 5 + 2], 1.1, 1e-4);
  }
  const OccupiedVoxels v = voxelize(cloud.points, cloud.sweep, VoxelGridConfig{});
  ASSERT_EQ(v.cells.numel(), 10);
  const int64_t plane = v.rows * v.columns;
  for (int k = 0; k < 10; ++k) {
    EXPECT_EQ(v.cells.data()[k] % plane, v.cells.data()[0] % plane);                // same row and column
    EXPECT_EQ((v.cells.data()[k] / plane) % 32, (v.cells.data()[0] / plane) % 32);  // same height bin
    EXPECT_EQ((v.cells.data()[k] / plane) / 32, k);                                 // its own sweep's channels
  }
  fs::remove_all(root);
}

TEST(SynthDataset, ParkedCarPointsStayInsideTheirBoxAcrossSweeps) {
  const NuScenes ns(generated().root, kVersion);
  const SceneFrames f = scene_frames(ns, 0);
  const Frame& frame = f.frames[10];
  const SweepCloud cloud = aggregate_sweeps(ns, f.sweeps, frame.sweep);
  const std::vector<BoxLabel> labels = frame_labels(ns, frame);
  int checked = 0;
  for (const BoxLabel& b : labels) {
    const SampleAnnotationRow& a = ns.tables().sample_annotation[size_t(b.annotation)];
    if (a.attribute_count == 0 || ns.tables().attribute[size_t(a.attributes[0])].name != "vehicle.parked" || a.num_lidar_pts < 50) continue;
    // Points of every sweep inside the box (grown by 0.2 m): a static object stays put after compensation.
    std::vector<int> per_sweep(cloud.lag_s.size(), 0);
    const double c = std::cos(b.yaw), s = std::sin(b.yaw);
    for (int64_t i = 0; i < cloud.points.size(0); ++i) {
      const float* p = cloud.points.data() + i * 5;
      const double dx = p[0] - b.x, dy = p[1] - b.y;
      const double u = c * dx + s * dy, w = -s * dx + c * dy;
      if (std::abs(u) <= b.length / 2 + 0.2 && std::abs(w) <= b.width / 2 + 0.2 && std::abs(p[2] - b.z) <= b.height / 2 + 0.2)
        ++per_sweep[size_t(cloud.sweep.data()[i])];
    }
    for (size_t k = 0; k < per_sweep.size(); ++k) EXPECT_GT(per_sweep[k], a.num_lidar_pts / 3) << "sweep " << k;
    EXPECT_NEAR(per_sweep[0], a.num_lidar_pts, a.num_lidar_pts * 0.1 + 2);
    if (++checked == 3) break;
  }
  EXPECT_GT(checked, 0);
}

TEST(SynthDataset, SplitsComeFromTheDatasetAndTheOfficialLists) {
  const NuScenes ns(generated().root, kVersion);
  EXPECT_EQ(split_scenes(ns, "synth_train"), (std::vector<Row>{0}));
  EXPECT_EQ(split_scenes(ns, "synth_val"), (std::vector<Row>{1}));
  const std::string e = error_of([&] { split_scenes(ns, "trian"); });
  EXPECT_TRUE(contains(e, "unknown split 'trian'")) << e;
  EXPECT_TRUE(contains(e, "synth_train")) << e;
  EXPECT_TRUE(contains(e, "mini_val")) << e;  // the official lists are known too
  EXPECT_TRUE(contains(error_of([&] { split_scenes(ns, "train"); }), "none of which is in"));
}

TEST(SynthDataset, CheckPassesOnTheGeneratedDataset) {
  const CheckReport report = check_dataset(generated().root, kVersion);
  for (const std::string& p : report.problems) ADD_FAILURE() << p;
  EXPECT_EQ(report.lidar_files, 160);
}

TEST(SynthDataset, CorruptedCopiesEachGiveTheirMessage) {
  // A missing table.
  {
    const std::string root = copy_dataset("no_table");
    fs::remove(root + "/" + kVersion + "/visibility.json");
    const std::string e = error_of([&] { NuScenes(root, kVersion); });
    EXPECT_TRUE(contains(e, "nuScenes table missing: " + root + "/" + kVersion + "/visibility.json")) << e;
    EXPECT_TRUE(contains(check_dataset(root, kVersion).problems.at(0), "table missing")) << check_dataset(root, kVersion).problems.at(0);
    fs::remove_all(root);
  }
  // A truncated table: malformed JSON with the byte offset.
  {
    const std::string root = copy_dataset("truncated_table");
    const std::string path = root + "/" + kVersion + "/sample_data.json";
    fs::resize_file(path, fs::file_size(path) / 2);
    const std::string e = error_of([&] { NuScenes(root, kVersion); });
    EXPECT_TRUE(contains(e, path + ": malformed JSON at byte ")) << e;
    fs::remove_all(root);
  }
  // A bit flipped inside a token: the reference no longer resolves (table, field, token named).
  {
    const std::string root = copy_dataset("bit_flip");
    const std::string path = root + "/" + kVersion + "/sample_annotation.json";
    std::string text;
    {
      std::ifstream in(path);
      text.assign(std::istreambuf_iterator<char>(in), {});
    }
    const size_t at = text.find("\"instance_token\": \"") + 19;
    text[at] = char(text[at] ^ 0x01);
    std::ofstream(path, std::ios::trunc) << text;
    const std::string e = error_of([&] { NuScenes(root, kVersion); });
    EXPECT_TRUE(contains(e, path + " row 0")) << e;
    EXPECT_TRUE(contains(e, "field 'instance_token'")) << e;
    EXPECT_TRUE(contains(e, "refers to no row of " + root + "/" + kVersion + "/instance.json")) << e;
    const CheckReport report = check_dataset(root, kVersion, {false, 1000});
    ASSERT_FALSE(report.ok());
    EXPECT_TRUE(contains(report.problems[0], "field 'instance_token'")) << report.problems[0];
    fs::remove_all(root);
  }
  // A deleted row: the ego poses of its sample_data no longer resolve; the check also lists it.
  {
    const std::string root = copy_dataset("deleted_row");
    const std::string path = root + "/" + kVersion + "/ego_pose.json";
    nlohmann::json rows = nlohmann::json::parse(std::ifstream(path));
    const std::string removed = rows[3]["token"];
    rows.erase(rows.begin() + 3);
    std::ofstream(path, std::ios::trunc) << rows.dump();
    const std::string e = error_of([&] { NuScenes(root, kVersion); });
    EXPECT_TRUE(contains(e, "field 'ego_pose_token' = '" + removed + "' refers to no row of")) << e;
    fs::remove_all(root);
  }
  // A broken chain: the check finds it (the reader alone would not).
  {
    const std::string root = copy_dataset("broken_chain");
    const std::string path = root + "/" + kVersion + "/sample.json";
    nlohmann::json rows = nlohmann::json::parse(std::ifstream(path));
    rows[2]["prev"] = rows[0]["token"];
    std::ofstream(path, std::ios::trunc) << rows.dump();
    const CheckReport report = check_dataset(root, kVersion, {false, 1000});
    ASSERT_FALSE(report.ok());
    bool found = false;
    for (const std::string& p : report.problems) found |= contains(p, "broken chain");
    EXPECT_TRUE(found);
    fs::remove_all(root);
  }
  // A truncated and a missing LiDAR file: the path and the sample_data token are named.
  {
    const std::string root = copy_dataset("bad_lidar");
    const NuScenes ns(root, kVersion);
    const SceneFrames f = scene_frames(ns, 0);
    const Row truncated = f.sweeps[size_t(f.frames[2].sweep)], missing = f.sweeps[size_t(f.frames[4].sweep)];
    fs::resize_file(ns.path_of(truncated), fs::file_size(ns.path_of(truncated)) - 7);
    fs::remove(ns.path_of(missing));
    const std::string e1 = error_of([&] { aggregate_sweeps(ns, f.sweeps, f.frames[2].sweep); });
    EXPECT_TRUE(contains(e1, ns.path_of(truncated))) << e1;
    EXPECT_TRUE(contains(e1, "not a multiple of 20")) << e1;
    EXPECT_TRUE(contains(e1, "sample_data token " + ns.token("sample_data", truncated))) << e1;
    const std::string e2 = error_of([&] { aggregate_sweeps(ns, f.sweeps, f.frames[4].sweep); });
    EXPECT_TRUE(contains(e2, "cannot open " + ns.path_of(missing))) << e2;
    EXPECT_TRUE(contains(e2, "sample_data token " + ns.token("sample_data", missing))) << e2;
    const CheckReport report = check_dataset(root, kVersion);
    ASSERT_EQ(report.problems.size(), 2u);
    EXPECT_TRUE(contains(report.problems[0] + report.problems[1], "not a multiple of 20"));
    EXPECT_TRUE(contains(report.problems[0] + report.problems[1], "LiDAR file missing"));
    fs::remove_all(root);
  }
}

TEST(SynthDataset, SameSeedSameBytes) {
  const std::string other = generated().root + "_again";
  fs::remove_all(other);
  synth::SynthOptions o;
  o.out = other;
  o.scenes = 2;
  o.seed = 7;
  o.scene_seconds = 4;
  o.quiet = true;
  synth::write_synthetic_dataset(o);
  auto slurp = [](const std::string& p) {
    std::ifstream in(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  for (const std::string& table : nuscenes_table_names())
    EXPECT_EQ(slurp(other + "/" + kVersion + "/" + table + ".json"), slurp(generated().root + "/" + kVersion + "/" + table + ".json"))
        << table;
  const NuScenes ns(other, kVersion);
  for (Row sd = 0; sd < Row(ns.tables().sample_data.size()); sd += 17)
    EXPECT_EQ(slurp(ns.path_of(sd)), slurp(generated().root + "/" + std::string(ns.filename(sd))));
  fs::remove_all(other);
}
