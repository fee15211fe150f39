// pnp_train: trains a model from a JSON config (see train/trainer.h, train/config.h): PnPNet
// (model.kind "pnpnet", the default: its detector first unless train.init_from, then the whole
// online loop on clips), the detector alone ("detector") or the w/o-track baseline ("wo_track").
//   pnp_train --config configs/synthetic_pnpnet.json [--out RUN_DIR] [--resume] [--steps N]
//   pnp_train --config C --print-config      the merged config: every key, the file's values over the defaults
#include <CLI/CLI.hpp>
#include <cstdio>

#include "autograd/error.h"
#include "autograd/runtime.h"
#include "train/trainer.h"

int main(int argc, char** argv) {
  CLI::App app{"pnp_train: train PnPNet, its detector or the w/o-track baseline"};
  pnp::TrainOptions options;
  bool print_config = false;
  app.add_option("--config", options.config_path,
                 "JSON config (configs/synthetic_pnpnet.json, synthetic_det.json, synthetic_wo_track.json)")
      ->required();
  app.add_option("--out", options.out_dir, "run folder (default runs/<config name>)");
  app.add_flag("--resume", options.resume, "continue from the newest checkpoint of the run folder");
  app.add_option("--steps", options.steps_override, "override train.steps");
  app.add_flag("--quiet", options.quiet, "no progress bar");
  app.add_flag("--print-config", print_config, "print the merged config (the file over the defaults) and exit");
  CLI11_PARSE(app, argc, argv);
  pnp::runtime_init();
  try {
    if (print_config) {
      const pnp::Json merged = pnp::load_config(options.config_path);
      pnp::run_config(merged, options.config_path);  // the same checks a run makes
      std::printf("%s\n", merged.dump(2).c_str());
      return 0;
    }
    const pnp::TrainResult r = pnp::run_training(options);
    if (r.already_complete) {
      std::printf("{\"run_dir\": \"%s\", \"already_complete_at_step\": %lld, \"checkpoint\": \"%s\"}\n", r.run_dir.c_str(),
                  (long long)r.last_step, r.last_checkpoint.c_str());
      return 0;
    }
    std::printf("{\"run_dir\": \"%s\", \"steps\": [%lld, %lld], \"seconds\": %.1f, \"final_loss\": %.5f, \"checkpoint\": \"%s\"}\n",
                r.run_dir.c_str(), (long long)r.first_step, (long long)r.last_step, r.seconds, r.final_loss, r.last_checkpoint.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pnp_train: %s\n", e.what());
    return 1;
  }
  return 0;
}
