// Detection-only training (pnp_train): the config's dataset (generated with pnp_synth first when
// its dataroot is empty), random clips of the training split loaded on a background thread, the
// detector, Adam with the step-decay schedule, and the run folder:
//   RUN_DIR/config.json          the merged config
//   RUN_DIR/metrics.jsonl        one JSON line per logging step (loss terms, lr, grad norm, rates)
//   RUN_DIR/checkpoints/step_N.h5 every checkpoint_every steps and at the end (atomic)
//   RUN_DIR/loss.png             the loss curves
// A NaN or infinite loss stops the run with a message; the last good checkpoint stays. --resume
// continues from the newest checkpoint: clip i depends only on (seed, i) and the model, optimizer
// and step come from the checkpoint, so the losses are those of an uninterrupted run.
#pragma once

#include <string>

#include "train/config.h"

namespace pnp {

struct TrainOptions {
  std::string config_path;
  std::string out_dir;        // "" = runs/<config name>
  bool resume = false;
  int64_t stop_after = -1;    // tests: stop after this many steps, as an interrupted run would
  int64_t steps_override = -1;
  bool quiet = false;
};

struct TrainResult {
  int64_t first_step = 0, last_step = 0;
  double seconds = 0, final_loss = 0;
  std::string run_dir, last_checkpoint;
};

TrainResult run_training(const TrainOptions& options);

}  // namespace pnp
