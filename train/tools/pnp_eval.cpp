// pnp_eval: the paper's metrics, printed in its Tables 1-3 layouts and written to DIR/metrics.json.
//   pnp_eval --config C --checkpoint CK --out DIR [--split S] [--tracker kf] [--oracle-detections]
//       runs the trained detector (or the ground truth with points) over every frame of the split
//       (default: the config's val_split), with the KF tracker when asked, writes the results
//       files and scores them (see train/detector_eval.h);
//   pnp_eval --results FILE.json --dataroot D --version V --split S --out DIR [--classes car,pedestrian]
//       scores a nuScenes results file from any method: a detection submission with the devkit's
//       detection AP (train/nusc_eval.h), a tracking one (boxes with tracking_id) with its tracking
//       metrics (train/nusc_tracking.h; --fixed-interpolation for the corrected weights); the classes
//       given, or else every class the file has boxes of (car when it has none).
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "autograd/atomic_file.h"
#include "autograd/error.h"
#include "autograd/runtime.h"
#include "data/devkit_names.h"
#include "data/splits.h"
#include "train/detector_eval.h"
#include "train/nusc_eval.h"
#include "train/nusc_tracking.h"

namespace {

// The detection classes a results file has boxes of, in the devkit's order; car when it has none.
std::vector<std::string> classes_in(const pnp::DetectionResults& results) {
  std::vector<std::string> out;
  for (const std::string& name : pnp::detection_names()) {
    bool found = false;
    for (const auto& [token, boxes] : results.boxes)
      for (const pnp::ResultBox& b : boxes) found |= b.detection_name == name;
    if (found) out.push_back(name);
  }
  if (out.empty()) out.push_back("car");
  return out;
}

// The tracking classes a results file has boxes of, in the devkit's order; car when it has none.
std::vector<std::string> tracking_classes_in(const pnp::TrackingResults& results) {
  std::vector<std::string> out;
  for (const std::string& name : pnp::tracking_names()) {
    bool found = false;
    for (const auto& [token, boxes] : results.boxes)
      for (const pnp::TrackingBox& b : boxes) found |= b.tracking_name == name;
    if (found) out.push_back(name);
  }
  if (out.empty()) out.push_back("car");
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pnp_eval: nuScenes detection metrics of a results file"};
  std::string results_path, dataroot, version, split, out, config, checkpoint;
  auto* results_opt = app.add_option("--results", results_path, "nuScenes detection results file (submission format)");
  auto* config_opt = app.add_option("--config", config, "the training config of the checkpoint");
  app.add_option("--checkpoint", checkpoint, "checkpoint from pnp_train (RUN_DIR/checkpoints/step_N.h5)");
  app.add_option("--dataroot", dataroot, "dataset root (with --results)");
  app.add_option("--version", version, "VERSION folder, e.g. v1.0-trainval or v1.0-synth (with --results)");
  app.add_option("--split", split, "split name (VERSION/splits.json or the official lists)");
  app.add_option("--out", out, "folder for metrics.json")->required();
  std::vector<std::string> classes;
  app.add_option("--classes", classes, "classes to score (with --results; default: those in the file)")->delimiter(',');
  bool fixed_interpolation = false;
  app.add_flag("--fixed-interpolation", fixed_interpolation,
               "tracking: interpolate missing keyframes with the corrected weights (the official numbers use the devkit's inverted ones)");
  std::string tracker;
  app.add_option("--tracker", tracker, "with --config: track the detections (kf: the Kalman-filter baseline)");
  bool oracle = false;
  app.add_flag("--oracle-detections", oracle, "with --config: the ground-truth boxes with LiDAR points (score 1) instead of the detector");
  results_opt->excludes(config_opt);
  CLI11_PARSE(app, argc, argv);
  pnp::runtime_init();
  try {
    if (!config.empty()) {
      PNP_CHECK(!checkpoint.empty() || oracle, "--config needs --checkpoint (or --oracle-detections)");
      pnp::DetectorEvalOptions o;
      o.config_path = config, o.checkpoint = checkpoint, o.out_dir = out, o.split = split, o.tracker = tracker,
      o.oracle_detections = oracle;
      const nlohmann::ordered_json metrics = pnp::evaluate_detector(o);
      const std::string method = std::string(oracle ? "oracle detections" : "PnPNet detector") + (tracker.empty() ? "" : " + " + tracker);
      std::printf("%s", pnp::format_detection_table(metrics, method).c_str());
      if (metrics.contains("nusc_tracking")) std::printf("%s", pnp::format_tracking_table(metrics, method).c_str());
      std::printf("%s", pnp::format_system_table(metrics, method).c_str());
      std::printf("wrote %s/metrics.json, results_nusc_det.json%s (%.1f frames/s)\n", out.c_str(),
                  tracker.empty() ? "" : ", results_nusc_track.json, fde_vs_recall.png",
                  metrics["inference"]["frames_per_s"].get<double>());
      return 0;
    }
    PNP_CHECK(!results_path.empty() && !dataroot.empty() && !version.empty() && !split.empty(),
              "give --config and --checkpoint, or --results with --dataroot, --version and --split");
    const auto t0 = std::chrono::steady_clock::now();
    const pnp::NuScenes ns(dataroot, version);
    const auto t1 = std::chrono::steady_clock::now();
    const nlohmann::ordered_json file = pnp::read_results_json(results_path);
    const bool tracking = pnp::is_tracking_submission(file);
    const auto t2 = std::chrono::steady_clock::now();
    nlohmann::ordered_json metrics;
    std::string table;
    const std::string method = std::filesystem::path(results_path).stem().string();
    if (tracking) {
      const pnp::TrackingResults results = pnp::tracking_results_from_json(file, results_path);
      pnp::TrackingEvalConfig eval;
      eval.classes = classes.empty() ? tracking_classes_in(results) : classes;
      for (const std::string& c : eval.classes)
        PNP_CHECK(pnp::is_tracking_name(c), "--classes: '", c, "' is not a nuScenes tracking class (the devkit knows ",
                  pnp::joined(pnp::tracking_names()), ")");
      eval.fixed_interpolation = fixed_interpolation;
      metrics = pnp::evaluate_tracking_results(ns, split, pnp::split_scenes(ns, split), results, eval);
      table = pnp::format_tracking_table(metrics, method);
    } else {
      const pnp::DetectionResults results = pnp::detection_results_from_json(file, results_path);
      pnp::DetectionEvalConfig eval;
      eval.classes = classes.empty() ? classes_in(results) : classes;
      for (const std::string& c : eval.classes)
        PNP_CHECK(pnp::is_detection_name(c), "--classes: '", c, "' is not a nuScenes detection class (the devkit knows ",
                  pnp::joined(pnp::detection_names()), ")");
      metrics = pnp::evaluate_detection_results(ns, split, pnp::split_scenes(ns, split), results, eval);
      table = pnp::format_detection_table(metrics, method);
    }
    const auto t3 = std::chrono::steady_clock::now();
    auto seconds = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
    metrics["seconds"] = {{"load_dataset", seconds(t0, t1)}, {"read_results", seconds(t1, t2)}, {"evaluate", seconds(t2, t3)}};
    std::filesystem::create_directories(out);
    const std::string path = out + "/metrics.json";
    pnp::write_file_atomic(path, metrics.dump(2) + "\n");
    std::printf("%s", table.c_str());
    std::printf("wrote %s (dataset %.1f s, results %.1f s, evaluation %.1f s)\n", path.c_str(), seconds(t0, t1), seconds(t1, t2),
                seconds(t2, t3));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pnp_eval: %s\n", e.what());
    return 1;
  }
  return 0;
}
