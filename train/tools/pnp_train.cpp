// pnp_train: trains a model from a JSON config (see train/trainer.h, train/config.h): PnPNet
// (model.kind "pnpnet", the default: its detector first unless train.init_from, then the whole
// online loop on clips), the detector alone ("detector") or the w/o-track baseline ("wo_track").
//   pnp_train --config configs/synthetic_pnpnet.json [--out RUN_DIR] [--resume] [--steps N]
//   pnp_train --config C --print-config      the merged config: every key, the file's values over the defaults
//   mpirun -np K pnp_train --config C        data-parallel on K processes, the same result as one (train/distributed.h)
//   pnp_train --config C --profile           after the run, time by op kind (autograd/profiler.h), also in RUN_DIR/profile.txt
#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>

#include "autograd/atomic_file.h"
#include "autograd/error.h"
#include "autograd/profiler.h"
#include "autograd/runtime.h"
#include "train/build_info.h"
#include "train/distributed.h"
#include "train/trainer.h"

int main(int argc, char** argv) {
  const pnp::Distributed world(argc, argv);  // the MPI world under mpirun, else one process
  CLI::App app{"pnp_train: train PnPNet, its detector or the w/o-track baseline"};
  pnp::TrainOptions options;
  bool print_config = false, profile = false;
  app.add_option("--config", options.config_path,
                 "JSON config (configs/synthetic_pnpnet.json, synthetic_det.json, synthetic_wo_track.json)")
      ->required();
  app.add_option("--out", options.out_dir, "run folder (default runs/<config name>)");
  app.add_flag("--resume", options.resume, "continue from the newest checkpoint of the run folder");
  app.add_option("--steps", options.steps_override, "override train.steps");
  app.add_flag("--quiet", options.quiet, "no progress bar");
  app.add_flag("--print-config", print_config, "print the merged config (the file over the defaults) and exit");
  app.add_flag("--profile", profile,
               "after the run, print the time of each op kind, forward and backward, with calls and GFLOP/s (also RUN_DIR/profile.txt)");
  std::string fault;
  app.add_option("--inject-fault", fault, "for the fault tests: KIND:RANK:STEP, KIND hang or exit, before that step (from 1)");
  app.set_version_flag("--build-info", pnp::build_info_line("pnp_train"),
                       "print the version, the git commit and the build's options, and exit");
  CLI11_PARSE(app, argc, argv);
  options.build = pnp::build_info_json();
  pnp::runtime_init();
  try {
    if (!fault.empty()) {
      const size_t a = fault.find(':'), b = fault.rfind(':');
      options.fault = fault.substr(0, a);
      PNP_CHECK(a != std::string::npos && b > a && (options.fault == "hang" || options.fault == "exit"), "--inject-fault ", fault,
                ": give KIND:RANK:STEP with KIND hang or exit, e.g. hang:1:3");
      options.fault_rank = std::stoi(fault.substr(a + 1, b - a - 1));
      options.fault_at_step = std::stoll(fault.substr(b + 1));
    }
    if (print_config) {
      const pnp::Json merged = pnp::load_config(options.config_path);
      pnp::run_config(merged, options.config_path);  // the same checks a run makes
      std::printf("%s\n", merged.dump(2).c_str());
      return 0;
    }
    if (profile) pnp::Profiler::set_enabled(true);
    const pnp::TrainResult r = pnp::run_training(options);
    if (!world.is_root()) return 0;  // rank 0 reports the run (and its own profile)
    if (profile) {
      const std::string table = pnp::Profiler::table();
      pnp::write_file_atomic(r.run_dir + "/profile.txt", table);
      std::printf("%s(written to %s/profile.txt)\n", table.c_str(), r.run_dir.c_str());
    }
    if (r.already_complete) {
      std::printf("{\"run_dir\": \"%s\", \"already_complete_at_step\": %lld, \"checkpoint\": \"%s\"}\n", r.run_dir.c_str(),
                  (long long)r.last_step, r.last_checkpoint.c_str());
      return 0;
    }
    std::printf("{\"run_dir\": \"%s\", \"steps\": [%lld, %lld], \"seconds\": %.1f, \"final_loss\": %.5f, \"checkpoint\": \"%s\"}\n",
                r.run_dir.c_str(), (long long)r.first_step, (long long)r.last_step, r.seconds, r.final_loss, r.last_checkpoint.c_str());
  } catch (const std::exception& e) {
    if (world.size() > 1) world.fail(e.what());  // names the rank and stops every process of the job
    std::fprintf(stderr, "pnp_train: %s\n", e.what());
    return 1;
  }
  return 0;
}
