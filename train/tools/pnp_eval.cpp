// pnp_eval: the detection metrics, printed in the paper's Table 1 layout and written to DIR/metrics.json.
//   pnp_eval --config C --checkpoint CK --out DIR [--split S]
//       runs the trained detector over every frame of the split (default: the config's val_split),
//       writes DIR/results_nusc_det.json and scores it (see train/detector_eval.h);
//   pnp_eval --results FILE.json --dataroot D --version V --split S --out DIR
//       scores a nuScenes detection results file from any detector (train/nusc_eval.h).
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "autograd/error.h"
#include "autograd/runtime.h"
#include "data/splits.h"
#include "train/detector_eval.h"
#include "train/nusc_eval.h"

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
  results_opt->excludes(config_opt);
  CLI11_PARSE(app, argc, argv);
  pnp::runtime_init();
  try {
    if (!config.empty()) {
      PNP_CHECK(!checkpoint.empty(), "--config needs --checkpoint");
      pnp::DetectorEvalOptions o{config, checkpoint, out, split, false};
      const nlohmann::ordered_json metrics = pnp::evaluate_detector(o);
      std::printf("%s", pnp::format_detection_table(metrics, "PnPNet detector (ours)").c_str());
      std::printf("wrote %s/metrics.json and %s/results_nusc_det.json (%.1f frames/s)\n", out.c_str(), out.c_str(),
                  metrics["inference"]["frames_per_s"].get<double>());
      return 0;
    }
    PNP_CHECK(!results_path.empty() && !dataroot.empty() && !version.empty() && !split.empty(),
              "give --config and --checkpoint, or --results with --dataroot, --version and --split");
    const auto t0 = std::chrono::steady_clock::now();
    const pnp::NuScenes ns(dataroot, version);
    const auto t1 = std::chrono::steady_clock::now();
    const pnp::DetectionResults results = pnp::read_detection_results(results_path);
    const auto t2 = std::chrono::steady_clock::now();
    nlohmann::ordered_json metrics = pnp::evaluate_detection_results(ns, split, pnp::split_scenes(ns, split), results);
    const auto t3 = std::chrono::steady_clock::now();
    auto seconds = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
    metrics["seconds"] = {{"load_dataset", seconds(t0, t1)}, {"read_results", seconds(t1, t2)}, {"evaluate", seconds(t2, t3)}};
    std::filesystem::create_directories(out);
    const std::string path = out + "/metrics.json", tmp = path + ".tmp";
    {
      std::ofstream f(tmp);
      f << metrics.dump(2) << "\n";
      f.close();
      PNP_CHECK(f, "cannot write ", tmp);
    }
    std::filesystem::rename(tmp, path);
    std::printf("%s", pnp::format_detection_table(metrics, std::filesystem::path(results_path).stem().string()).c_str());
    std::printf("wrote %s (dataset %.1f s, results %.1f s, evaluation %.1f s)\n", path.c_str(), seconds(t0, t1), seconds(t1, t2),
                seconds(t2, t3));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pnp_eval: %s\n", e.what());
    return 1;
  }
  return 0;
}
