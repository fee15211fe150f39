// pnp_train: trains the detector from a JSON config (see train/trainer.h, train/config.cpp).
//   pnp_train --config configs/synthetic_det.json [--out RUN_DIR] [--resume] [--steps N]
#include <CLI/CLI.hpp>
#include <cstdio>

#include "autograd/error.h"
#include "autograd/runtime.h"
#include "train/trainer.h"

int main(int argc, char** argv) {
  CLI::App app{"pnp_train: train PnPNet's detector"};
  pnp::TrainOptions options;
  app.add_option("--config", options.config_path, "JSON config (configs/synthetic_det.json)")->required();
  app.add_option("--out", options.out_dir, "run folder (default runs/<config name>)");
  app.add_flag("--resume", options.resume, "continue from the newest checkpoint of the run folder");
  app.add_option("--steps", options.steps_override, "override train.steps");
  app.add_flag("--quiet", options.quiet, "no progress bar");
  CLI11_PARSE(app, argc, argv);
  pnp::runtime_init();
  try {
    const pnp::TrainResult r = pnp::run_training(options);
    std::printf("{\"run_dir\": \"%s\", \"steps\": [%lld, %lld], \"seconds\": %.1f, \"final_loss\": %.5f, \"checkpoint\": \"%s\"}\n",
                r.run_dir.c_str(), (long long)r.first_step, (long long)r.last_step, r.seconds, r.final_loss, r.last_checkpoint.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pnp_train: %s\n", e.what());
    return 1;
  }
  return 0;
}
