// pnp_eval: scores a nuScenes detection results file (from our detector or any other) on a split:
//   pnp_eval --results FILE.json --dataroot D --version V --split S --out DIR
// writes DIR/metrics.json (nuScenes detection AP for car at 0.5/1/2/4 m and their mean; AP and
// maximum recall at BEV IoU 0.1 / 0.5) and prints the paper's Table 1 layout. Running our own
// detector over a split (--config/--checkpoint) arrives with the detector.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "autograd/error.h"
#include "autograd/runtime.h"
#include "data/splits.h"
#include "train/nusc_eval.h"

int main(int argc, char** argv) {
  CLI::App app{"pnp_eval: nuScenes detection metrics of a results file"};
  std::string results_path, dataroot, version, split, out;
  app.add_option("--results", results_path, "nuScenes detection results file (submission format)")->required();
  app.add_option("--dataroot", dataroot, "dataset root")->required();
  app.add_option("--version", version, "VERSION folder, e.g. v1.0-trainval or v1.0-synth")->required();
  app.add_option("--split", split, "split name (VERSION/splits.json or the official lists)")->required();
  app.add_option("--out", out, "folder for metrics.json")->required();
  CLI11_PARSE(app, argc, argv);
  pnp::runtime_init();
  try {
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
