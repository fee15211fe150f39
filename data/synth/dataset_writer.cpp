// The synthetic dataset writer; see dataset_writer.h.
#include "data/synth/dataset_writer.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>

#include "autograd/error.h"
#include "autograd/progress.h"
#include "autograd/rng.h"
#include "data/image.h"
#include "data/pointcloud.h"
#include "data/synth/lidar.h"
#include "data/synth/world.h"

namespace pnp::synth {

namespace {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

constexpr int64_t kSweepPeriodUs = 50000;   // 20 Hz
constexpr int kSweepsPerKeyframe = 10;      // 2 Hz keyframes
constexpr int kHistorySweeps = 9;           // sweeps before the first keyframe
constexpr int64_t kFirstTimestampUs = 1538000000000000;  // 2018-09-26, as µs since the epoch
constexpr int64_t kSceneSpacingUs = 1000000000;          // 1000 s between scene starts
constexpr double kMapResolution = 0.1;                   // m per pixel, as nuScenes' map masks

uint64_t splitmix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// A 32-hex token, unique per (seed, table tag, index).
std::string make_token(uint64_t seed, uint64_t tag, uint64_t index) {
  const uint64_t a = splitmix(seed ^ splitmix(tag * 0x100000001b3ULL ^ index));
  const uint64_t b = splitmix(a ^ 0x5851f42d4c957f2dULL ^ index);
  char buf[33];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", (unsigned long long)a, (unsigned long long)b);
  return buf;
}

enum Tag : uint64_t { kSensor = 1, kCalib, kEgo, kLog, kMap, kCategory, kAttribute, kInstance, kScene, kSample, kSampleData, kAnnotation };

std::array<double, 4> yaw_quaternion(double yaw) { return {std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)}; }

// One output table: a JSON list written row by row into a temporary file, renamed at the end.
class TableStream {
 public:
  TableStream(const fs::path& folder, const std::string& name) : path_(folder / (name + ".json")), tmp_(folder / (name + ".json.tmp")) {
    out_.open(tmp_, std::ios::binary);
    PNP_CHECK(out_, "pnp_synth: cannot write ", tmp_.string());
    out_ << "[";
  }
  void add(const ojson& row) {
    out_ << (rows_++ == 0 ? "\n" : ",\n") << row.dump(1);
  }
  int64_t rows() const { return rows_; }
  void close() {
    out_ << "\n]\n";
    out_.close();
    PNP_CHECK(out_, "pnp_synth: writing ", tmp_.string(), " failed (disk full?)");
    fs::rename(tmp_, path_);
  }

 private:
  fs::path path_, tmp_;
  std::ofstream out_;
  int64_t rows_ = 0;
};

struct Tables {
  std::map<std::string, std::unique_ptr<TableStream>> streams;
  TableStream& operator[](const std::string& name) { return *streams.at(name); }
};

const std::vector<std::pair<std::string, std::string>>& categories() {
  static const std::vector<std::pair<std::string, std::string>> c = {
      {"human.pedestrian.adult", "Adult subcategory."},
      {"human.pedestrian.child", "Child subcategory."},
      {"human.pedestrian.wheelchair", "Wheelchairs."},
      {"human.pedestrian.stroller", "Strollers."},
      {"human.pedestrian.personal_mobility", "Small electric or self-propelled vehicles."},
      {"human.pedestrian.police_officer", "Police officer."},
      {"human.pedestrian.construction_worker", "Construction worker."},
      {"animal", "All animals."},
      {"vehicle.car", "Vehicle designed primarily for personal use."},
      {"vehicle.motorcycle", "Gasoline or electric powered 2-wheeled vehicle."},
      {"vehicle.bicycle", "Human or electric powered 2-wheeled vehicle."},
      {"vehicle.bus.bendy", "Bendy bus subcategory."},
      {"vehicle.bus.rigid", "Rigid bus subcategory."},
      {"vehicle.truck", "Vehicles primarily designed to haul cargo."},
      {"vehicle.construction", "Vehicles primarily designed for construction."},
      {"vehicle.emergency.ambulance", "All types of ambulances."},
      {"vehicle.emergency.police", "All types of police vehicles."},
      {"vehicle.trailer", "Any vehicle trailer."},
      {"movable_object.barrier", "Temporary road barrier."},
      {"movable_object.trafficcone", "All types of traffic cone."},
      {"movable_object.pushable_pullable", "Objects that a pedestrian may push or pull."},
      {"movable_object.debris", "Movable object that is left on the driveable surface."},
      {"static_object.bicycle_rack", "Area or device intended to park or secure the bicycles."}};
  return c;
}

const std::vector<std::pair<std::string, std::string>>& attributes() {
  static const std::vector<std::pair<std::string, std::string>> a = {
      {"vehicle.moving", "Vehicle is moving."},
      {"vehicle.stopped", "Vehicle, with a driver/rider in/on it, is currently stationary but has an intent to move."},
      {"vehicle.parked", "Vehicle is stationary (usually for longer duration) with no immediate intent to move."},
      {"cycle.with_rider", "There is a rider on the bicycle or motorcycle."},
      {"cycle.without_rider", "There is NO rider on the bicycle or motorcycle."},
      {"pedestrian.sitting_lying_down", "The human is sitting or lying down."},
      {"pedestrian.standing", "The human is standing."},
      {"pedestrian.moving", "The human is moving."}};
  return a;
}

// The sensors: LIDAR_TOP always; cameras and radars only in metadata-only mode.
struct SensorSpec {
  std::string channel, modality;
  double rate_hz;
  std::array<double, 3> translation;
  double yaw;
};

const std::vector<SensorSpec>& sensor_suite() {
  static const std::vector<SensorSpec> s = {
      {"LIDAR_TOP", "lidar", 20, {0.943713, 0.0, 1.84023}, -M_PI / 2},
      {"CAM_FRONT", "camera", 12, {1.70, 0.0, 1.51}, 0},
      {"CAM_FRONT_RIGHT", "camera", 12, {1.55, -0.49, 1.50}, -0.96},
      {"CAM_FRONT_LEFT", "camera", 12, {1.52, 0.49, 1.51}, 0.96},
      {"CAM_BACK", "camera", 12, {0.03, 0.0, 1.57}, M_PI},
      {"CAM_BACK_LEFT", "camera", 12, {1.04, 0.48, 1.56}, 1.92},
      {"CAM_BACK_RIGHT", "camera", 12, {1.04, -0.48, 1.56}, -1.92},
      {"RADAR_FRONT", "radar", 13, {3.41, 0.0, 0.5}, 0},
      {"RADAR_FRONT_LEFT", "radar", 13, {2.42, 0.80, 0.5}, 1.54},
      {"RADAR_FRONT_RIGHT", "radar", 13, {2.42, -0.80, 0.5}, -1.54},
      {"RADAR_BACK_LEFT", "radar", 13, {-0.56, 0.63, 0.5}, 3.05},
      {"RADAR_BACK_RIGHT", "radar", 13, {-0.56, -0.63, 0.5}, -3.05}};
  return s;
}

std::string visibility_token(double visible_fraction) {
  if (visible_fraction < 0.4) return "1";
  if (visible_fraction < 0.6) return "2";
  if (visible_fraction < 0.8) return "3";
  return "4";
}

uint64_t scene_seed(uint64_t seed, int scene) { return splitmix(seed * 0x9e3779b97f4a7c15ULL + uint64_t(scene) * 2 + 1); }
uint64_t town_seed(uint64_t seed, int town) { return splitmix(seed * 0xc2b2ae3d27d4eb4fULL + uint64_t(town) * 2 + 2); }

// Exceptions cannot leave an OpenMP loop (std::terminate): the first is kept and rethrown after it.
class ParallelErrors {
 public:
  template <class F>
  void run(F&& f) {
    try {
      f();
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!first_) first_ = std::current_exception();
    }
  }
  void rethrow() {
    if (first_) std::rethrow_exception(first_);
  }

 private:
  std::mutex mutex_;
  std::exception_ptr first_;
};

// What the writer keeps of one keyframe sweep's ray-cast.
struct KeyframeCast {
  std::vector<int32_t> hits;
  std::vector<float> visible;
};

}  // namespace

SynthResult write_synthetic_dataset(const SynthOptions& opt) {
  PNP_CHECK(!opt.out.empty(), "pnp_synth: --out is required");
  PNP_CHECK(opt.scenes >= 1, "pnp_synth: --scenes must be >= 1, got ", opt.scenes);
  PNP_CHECK(opt.towns >= 1, "pnp_synth: towns must be >= 1");
  PNP_CHECK(opt.scene_seconds >= 1, "pnp_synth: scene_seconds must be >= 1 s");
  const auto t_start = std::chrono::steady_clock::now();
  const fs::path root(opt.out), folder = root / opt.version;
  fs::create_directories(folder);
  fs::create_directories(root / "samples" / "LIDAR_TOP");
  fs::create_directories(root / "sweeps" / "LIDAR_TOP");
  fs::create_directories(root / "maps");

  Tables tables;
  for (const char* name : {"sensor", "calibrated_sensor", "ego_pose", "log", "map", "category", "attribute", "visibility",
                                  "instance", "scene", "sample", "sample_data", "sample_annotation"})
    tables.streams[name] = std::make_unique<TableStream>(folder, name);

  const uint64_t seed = opt.seed;
  const std::vector<SensorSpec>& suite = sensor_suite();
  const size_t sensor_count = opt.metadata_only ? suite.size() : 1;
  for (size_t s = 0; s < sensor_count; ++s)
    tables["sensor"].add(ojson{{"token", make_token(seed, kSensor, s)}, {"channel", suite[s].channel}, {"modality", suite[s].modality}});
  std::map<std::string, std::string> category_token, attribute_token;
  for (size_t i = 0; i < categories().size(); ++i) {
    category_token[categories()[i].first] = make_token(seed, kCategory, i);
    tables["category"].add(ojson{{"token", category_token[categories()[i].first]}, {"name", categories()[i].first},
                                 {"description", categories()[i].second}});
  }
  for (size_t i = 0; i < attributes().size(); ++i) {
    attribute_token[attributes()[i].first] = make_token(seed, kAttribute, i);
    tables["attribute"].add(ojson{{"token", attribute_token[attributes()[i].first]}, {"name", attributes()[i].first},
                                  {"description", attributes()[i].second}});
  }
  const char* levels[4][2] = {{"v0-40", "visibility of whole object is between 0 and 40%"},
                              {"v40-60", "visibility of whole object is between 40 and 60%"},
                              {"v60-80", "visibility of whole object is between 60 and 80%"},
                              {"v80-100", "visibility of whole object is between 80 and 100%"}};
  for (int i = 0; i < 4; ++i)
    tables["visibility"].add(ojson{{"token", std::to_string(i + 1)}, {"level", levels[i][0]}, {"description", levels[i][1]}});

  // Towns and their map masks.
  const int town_count = std::min(opt.towns, opt.scenes);
  std::vector<std::unique_ptr<Town>> towns;
  for (int k = 0; k < town_count; ++k) towns.push_back(std::make_unique<Town>(town_seed(seed, k)));
  ParallelErrors errors;
  #pragma omp parallel for schedule(dynamic, 1)
  for (int k = 0; k < town_count; ++k) {
    errors.run([&] {
      int rows = 0, cols = 0;
      double ox = 0, oy = 0;
      const std::vector<uint8_t> mask = towns[size_t(k)]->drivable_mask(kMapResolution, rows, cols, ox, oy);
      write_gray_png((root / "maps" / (make_token(seed, kMap, uint64_t(k)) + ".png")).string(), mask, rows, cols);
    });
  }
  errors.rethrow();
  for (int k = 0; k < town_count; ++k) {
    ojson logs = ojson::array();
    for (int s = k; s < opt.scenes; s += town_count) logs.push_back(make_token(seed, kLog, uint64_t(s)));
    tables["map"].add(ojson{{"token", make_token(seed, kMap, uint64_t(k))},
                            {"log_tokens", logs},
                            {"category", "semantic_prior"},
                            {"filename", "maps/" + make_token(seed, kMap, uint64_t(k)) + ".png"}});
  }

  SynthResult result;
  const int sweeps_per_scene = int(std::lround(opt.scene_seconds * 20));
  const int keyframes = (sweeps_per_scene - 1 - kHistorySweeps) / kSweepsPerKeyframe + 1;
  const int chain_sweeps = kHistorySweeps + (keyframes - 1) * kSweepsPerKeyframe + 1;  // ends at the last keyframe
  PNP_CHECK(keyframes >= 2, "pnp_synth: scenes of ", opt.scene_seconds, " s give fewer than 2 keyframes");
  ProgressBar progress("pnp_synth", int64_t(opt.scenes) * (opt.metadata_only ? 1 : chain_sweeps), opt.metadata_only ? "scenes" : "sweeps",
                       opt.quiet);
  uint64_t sample_data_counter = 0, ego_counter = 0, annotation_counter = 0, instance_counter = 0;
  std::vector<std::string> scene_names;
  const LidarConfig lidar_config;

  for (int s = 0; s < opt.scenes; ++s) {
    const Town& town = *towns[size_t(s % town_count)];
    SceneConfig scene_config;
    scene_config.duration_s = opt.scene_seconds;
    const Scene scene(town, scene_seed(seed, s), scene_config);
    const int64_t t0 = kFirstTimestampUs + int64_t(s) * kSceneSpacingUs;
    char name_buf[32];
    std::snprintf(name_buf, sizeof name_buf, "synth-%04d", s);
    const std::string scene_name = name_buf, scene_token = make_token(seed, kScene, uint64_t(s)),
                      log_token = make_token(seed, kLog, uint64_t(s));
    scene_names.push_back(scene_name);
    const std::string logfile = "synth-" + std::to_string(seed) + "-" + std::to_string(s);

    // Calibrated sensors of this scene (one per sensor per log, as in nuScenes).
    std::vector<std::string> calib_tokens;
    for (size_t k = 0; k < sensor_count; ++k) {
      const SensorSpec& sp = suite[k];
      calib_tokens.push_back(make_token(seed, kCalib, uint64_t(s) * 64 + k));
      ojson intrinsic = ojson::array();
      if (sp.modality == "camera") intrinsic = ojson{{1266.4, 0.0, 816.3}, {0.0, 1266.4, 491.5}, {0.0, 0.0, 1.0}};
      tables["calibrated_sensor"].add(ojson{{"token", calib_tokens.back()},
                                            {"sensor_token", make_token(seed, kSensor, k)},
                                            {"translation", sp.translation},
                                            {"rotation", yaw_quaternion(sp.yaw)},
                                            {"camera_intrinsic", intrinsic}});
    }

    // Keyframe times and sample tokens.
    auto sweep_time = [&](int k) { return double(k) * kSweepPeriodUs * 1e-6; };
    auto sweep_stamp = [&](int k) { return t0 + int64_t(k) * kSweepPeriodUs; };
    std::vector<std::string> sample_tokens;
    std::vector<int64_t> sample_stamps;
    std::vector<int> keyframe_sweep;
    for (int j = 0; j < keyframes; ++j) {
      keyframe_sweep.push_back(kHistorySweeps + j * kSweepsPerKeyframe);
      sample_tokens.push_back(make_token(seed, kSample, uint64_t(result.samples) + uint64_t(j)));
      sample_stamps.push_back(sweep_stamp(keyframe_sweep.back()));
    }

    // Actors at the keyframes; which are annotated (a contiguous span of keyframes in range).
    std::vector<std::vector<ActorState>> key_actors(static_cast<size_t>(keyframes));
    for (int j = 0; j < keyframes; ++j) key_actors[size_t(j)] = scene.actors(sweep_time(keyframe_sweep[size_t(j)]));
    const int32_t actor_count = scene.actor_count();
    std::vector<int> first_key(size_t(actor_count), -1), last_key(size_t(actor_count), -1);
    for (int j = 0; j < keyframes; ++j) {
      const Pose2D ego = scene.ego_pose(sweep_time(keyframe_sweep[size_t(j)]));
      for (const ActorState& a : key_actors[size_t(j)]) {
        if (std::hypot(a.box.x - ego.x, a.box.y - ego.y) >= opt.annotation_range_m) continue;
        if (first_key[size_t(a.actor_id)] < 0) first_key[size_t(a.actor_id)] = j;
        last_key[size_t(a.actor_id)] = j;
      }
    }

    // Ray-cast every LiDAR sweep (in parallel, one RNG stream per sweep) and write its file.
    std::vector<KeyframeCast> casts(static_cast<size_t>(keyframes));
    const RigidTransform lidar_to_ego =
        RigidTransform::from_pose(suite[0].translation, yaw_quaternion(suite[0].yaw));
    auto lidar_filename = [&](int k) {
      const bool key = k >= kHistorySweeps && (k - kHistorySweeps) % kSweepsPerKeyframe == 0;
      return std::string(key ? "samples" : "sweeps") + "/LIDAR_TOP/" + logfile + "__LIDAR_TOP__" + std::to_string(sweep_stamp(k)) + ".pcd.bin";
    };
    int64_t scene_points = 0;
    if (!opt.metadata_only) {
      #pragma omp parallel for schedule(dynamic, 1) reduction(+ : scene_points)
      for (int k = 0; k < chain_sweeps; ++k) {
        errors.run([&] {
        const double t = sweep_time(k);
        const Pose2D ego = scene.ego_pose(t);
        const RigidTransform ego_to_global = RigidTransform::from_pose({ego.x, ego.y, 0}, yaw_quaternion(ego.yaw));
        Rng rng(splitmix(scene_seed(seed, s) ^ (uint64_t(k) * 0x9e3779b97f4a7c15ULL)));
        const std::vector<ActorState> actors = scene.actors(t);
        LidarSweep sweep = cast_sweep(town, actors, ego_to_global * lidar_to_ego, lidar_config, rng);
        const fs::path path = root / lidar_filename(k);
        {
          std::ofstream file(path.string() + ".tmp", std::ios::binary);
          file.write(reinterpret_cast<const char*>(sweep.points.data()), std::streamsize(sweep.points.size() * sizeof(float)));
          file.close();
          PNP_CHECK(file, "pnp_synth: writing ", path.string(), " failed (disk full?)");
        }
        fs::rename(path.string() + ".tmp", path);
        scene_points += int64_t(sweep.points.size() / 5);
        const int rel = k - kHistorySweeps;
        if (rel >= 0 && rel % kSweepsPerKeyframe == 0)
          casts[size_t(rel / kSweepsPerKeyframe)] = {std::move(sweep.actor_hits), std::move(sweep.visible_fraction)};
        progress.tick();
        });
      }
      errors.rethrow();
    }
    result.points += scene_points;

    // Sample rows.
    for (int j = 0; j < keyframes; ++j)
      tables["sample"].add(ojson{{"token", sample_tokens[size_t(j)]},
                                 {"timestamp", sample_stamps[size_t(j)]},
                                 {"prev", j > 0 ? sample_tokens[size_t(j - 1)] : ""},
                                 {"next", j + 1 < keyframes ? sample_tokens[size_t(j + 1)] : ""},
                                 {"scene_token", scene_token}});

    // sample_data + ego_pose rows, sensor by sensor (each sensor's chain in time order).
    const double last_key_time = sweep_time(keyframe_sweep.back());
    for (size_t k = 0; k < sensor_count; ++k) {
      const SensorSpec& sp = suite[k];
      std::vector<double> times;  // seconds from the scene start
      std::vector<int> key_of;    // keyframe index when the reading is a keyframe, else -1
      if (k == 0) {
        for (int i = 0; i < chain_sweeps; ++i) {
          times.push_back(sweep_time(i));
          const int rel = i - kHistorySweeps;
          key_of.push_back(rel >= 0 && rel % kSweepsPerKeyframe == 0 ? rel / kSweepsPerKeyframe : -1);
        }
      } else {
        const double offset = 0.01 * double(k);
        for (double tt = offset; tt <= last_key_time + 1e-9; tt += 1.0 / sp.rate_hz) times.push_back(tt);
        key_of.assign(times.size(), -1);
        for (int j = 0; j < keyframes; ++j) {  // the reading nearest each keyframe
          const double tk = sweep_time(keyframe_sweep[size_t(j)]);
          size_t best = 0;
          for (size_t i = 1; i < times.size(); ++i)
            if (std::abs(times[i] - tk) < std::abs(times[best] - tk)) best = i;
          key_of[best] = j;
        }
      }
      const uint64_t first_sd = sample_data_counter;
      for (size_t i = 0; i < times.size(); ++i) {
        const double tt = times[i];
        const int64_t stamp = t0 + int64_t(std::llround(tt * 1e6));
        const Pose2D ego = scene.ego_pose(std::min(tt, scene.duration()));
        const std::string ego_token = make_token(seed, kEgo, ego_counter++);
        tables["ego_pose"].add(ojson{{"token", ego_token},
                                     {"timestamp", stamp},
                                     {"rotation", yaw_quaternion(ego.yaw)},
                                     {"translation", {ego.x, ego.y, 0.0}}});
        // The sample of a reading: its own keyframe, else the next keyframe in time (the last for readings after it).
        int sample_index = key_of[i];
        if (sample_index < 0) {
          sample_index = keyframes - 1;
          for (int j = 0; j < keyframes; ++j)
            if (sample_stamps[size_t(j)] >= stamp) { sample_index = j; break; }
        }
        std::string filename, format = sp.modality == "camera" ? "jpg" : "pcd";
        if (k == 0) {
          filename = lidar_filename(int(i));
        } else {
          filename = std::string(key_of[i] >= 0 ? "samples/" : "sweeps/") + sp.channel + "/" + logfile + "__" + sp.channel + "__" +
                     std::to_string(stamp) + (sp.modality == "camera" ? ".jpg" : ".pcd");
        }
        const uint64_t id = first_sd + i;
        tables["sample_data"].add(ojson{{"token", make_token(seed, kSampleData, id)},
                                        {"sample_token", sample_tokens[size_t(sample_index)]},
                                        {"ego_pose_token", ego_token},
                                        {"calibrated_sensor_token", calib_tokens[k]},
                                        {"timestamp", stamp},
                                        {"fileformat", format},
                                        {"is_key_frame", key_of[i] >= 0},
                                        {"height", sp.modality == "camera" ? 900 : 0},
                                        {"width", sp.modality == "camera" ? 1600 : 0},
                                        {"filename", filename},
                                        {"prev", i > 0 ? make_token(seed, kSampleData, id - 1) : ""},
                                        {"next", i + 1 < times.size() ? make_token(seed, kSampleData, id + 1) : ""}});
      }
      sample_data_counter += times.size();
    }

    // Instances and annotations.
    int annotated_cars = 0, annotated_peds = 0;
    for (int32_t a = 0; a < actor_count; ++a) {
      if (first_key[size_t(a)] < 0) continue;
      const int f = first_key[size_t(a)], l = last_key[size_t(a)], n = l - f + 1;
      const ActorKind kind = key_actors[size_t(f)][size_t(a)].kind;
      (kind == ActorKind::Car ? annotated_cars : annotated_peds) += 1;
      const std::string category = kind == ActorKind::Car ? "vehicle.car" : "human.pedestrian.adult";
      const std::string instance_token = make_token(seed, kInstance, instance_counter++);
      const uint64_t first_ann = annotation_counter;
      tables["instance"].add(ojson{{"token", instance_token},
                                   {"category_token", category_token.at(category)},
                                   {"nbr_annotations", n},
                                   {"first_annotation_token", make_token(seed, kAnnotation, first_ann)},
                                   {"last_annotation_token", make_token(seed, kAnnotation, first_ann + uint64_t(n - 1))}});
      for (int j = f; j <= l; ++j) {
        const ActorState& st = key_actors[size_t(j)][size_t(a)];
        PNP_CHECK(st.actor_id == a, "synthetic world: actors(t) must keep their order (actor ", a, ")");
        SynthBox box;
        box.token = make_token(seed, kAnnotation, annotation_counter);
        box.sample_token = sample_tokens[size_t(j)];
        box.instance_token = instance_token;
        box.category = category;
        box.attribute = st.attribute;
        box.translation = {st.box.x, st.box.y, st.box.z};
        box.size = {st.box.width, st.box.length, st.box.height};
        box.rotation = yaw_quaternion(st.box.yaw);
        double visible = 0;
        if (opt.metadata_only) {
          const Pose2D ego = scene.ego_pose(sweep_time(keyframe_sweep[size_t(j)]));
          const double d = std::hypot(st.box.x - ego.x, st.box.y - ego.y);
          box.num_lidar_pts = int32_t(d < 60 ? std::lround(4000.0 / (1.0 + d * d / 4.0)) : 0);
          visible = 1.0;
        } else {
          box.num_lidar_pts = casts[size_t(j)].hits[size_t(a)];
          visible = casts[size_t(j)].visible[size_t(a)];
        }
        box.visibility = visibility_token(visible);
        tables["sample_annotation"].add(
            ojson{{"token", box.token},
                  {"sample_token", box.sample_token},
                  {"instance_token", instance_token},
                  {"visibility_token", box.visibility},
                  {"attribute_tokens", {attribute_token.at(box.attribute)}},
                  {"translation", box.translation},
                  {"size", box.size},
                  {"rotation", box.rotation},
                  {"prev", j > f ? make_token(seed, kAnnotation, annotation_counter - 1) : ""},
                  {"next", j < l ? make_token(seed, kAnnotation, annotation_counter + 1) : ""},
                  {"num_lidar_pts", box.num_lidar_pts},
                  {"num_radar_pts", 0}});
        ++annotation_counter;
        if (opt.return_boxes) result.boxes.push_back(std::move(box));
      }
    }

    char description[160];
    std::snprintf(description, sizeof description, "synthetic town %d, seed %llu: %d cars and %d pedestrians annotated", s % town_count,
                  (unsigned long long)seed, annotated_cars, annotated_peds);
    tables["scene"].add(ojson{{"token", scene_token},
                              {"log_token", log_token},
                              {"nbr_samples", keyframes},
                              {"first_sample_token", sample_tokens.front()},
                              {"last_sample_token", sample_tokens.back()},
                              {"name", scene_name},
                              {"description", description}});
    tables["log"].add(ojson{{"token", log_token},
                            {"logfile", logfile},
                            {"vehicle", "synth-ego"},
                            {"date_captured", "2018-09-26"},
                            {"location", "synth-town-" + std::to_string(s % town_count)}});
    result.samples += keyframes;
    if (opt.metadata_only) progress.tick();
  }
  progress.finish();

  result.sample_data = int64_t(sample_data_counter);
  result.annotations = int64_t(annotation_counter);
  result.instances = int64_t(instance_counter);
  for (auto& [name, stream] : tables.streams) stream->close();

  // Custom splits: the last scenes are validation.
  const int val = opt.scenes >= 2 ? std::max(1, int(std::lround(opt.scenes * opt.val_fraction))) : 0;
  ojson splits{{"synth_train", ojson::array()}, {"synth_val", ojson::array()}};
  for (int s = 0; s < opt.scenes; ++s) splits[s < opt.scenes - val ? "synth_train" : "synth_val"].push_back(scene_names[size_t(s)]);
  {
    std::ofstream out(folder / "splits.json.tmp");
    out << splits.dump(2) << "\n";
    out.close();
    PNP_CHECK(out, "pnp_synth: cannot write ", (folder / "splits.json").string());
  }
  fs::rename(folder / "splits.json.tmp", folder / "splits.json");
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return result;
}

}  // namespace pnp::synth
