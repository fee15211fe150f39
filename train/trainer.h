// Detection-only training (pnp_train): the config's dataset (generated with pnp_synth first when
// its dataroot is empty), random clips of the training split loaded on a background thread, the
// detector, Adam with the step-decay schedule, and the run folder:
//   RUN_DIR/config.json          the merged config
//   RUN_DIR/metrics.jsonl        one JSON line per logging step: the window's mean of every loss
//                                term (a named map: a new term is one line), lr, grad norm, rates, exchange_s (the
//                                gradient sum's seconds a step: train/distributed.h)
//   RUN_DIR/checkpoints/step_N.h5 every checkpoint_every steps and at the end (atomic)
//   RUN_DIR/loss.png             the loss curves
// A NaN or infinite loss or gradient norm stops the run with a message naming the step (counted
// from 1, as metrics.jsonl and the checkpoints count) and the clip; the last good checkpoint stays. --resume continues from the newest
// checkpoint: clip i depends only on (seed, i) and the model, optimizer and step come from the checkpoint, so the losses are those of an
// uninterrupted run. Resuming a finished run says so and does nothing.
// Under mpirun (train/distributed.h) each rank takes its share of every step's clips, the
// gradients are summed in one fixed order (the result is that of one process, bit for bit), and
// rank 0 alone writes the run folder; every rank resumes from its checkpoints, at any rank count.
#pragma once

#include <string>

#include "train/config.h"

namespace pnp {

struct TrainOptions {
  std::string config_path;
  std::string out_dir;  // "" = runs/<config name>
  bool resume = false;
  int64_t stop_after = -1;  // tests: stop after this many steps, as an interrupted run would
  int64_t steps_override = -1;
  bool quiet = false;
  Json build;  // the binary's facts (train/build_info.h), appended to RUN_DIR/build.json at each start or resume; null: none
  int64_t nan_weight_at_step = -1;  // tests: a weight becomes NaN before step N (1-based, as logged), as in a diverged run
  std::string fault;                // tests (--inject-fault): "hang" or "exit" on rank fault_rank before step fault_at_step
  int fault_rank = -1;
  int64_t fault_at_step = -1;
};

struct TrainResult {
  int64_t first_step = 0, last_step = 0;
  bool already_complete = false;  // --resume on a run that had reached train.steps: nothing was done
  double seconds = 0, final_loss = 0;
  std::string run_dir, last_checkpoint;
};

TrainResult run_training(const TrainOptions& options);

// A run's checkpoint file name at `step`: step_%08d.h5 (RUN_DIR/checkpoints/).
std::string checkpoint_name(int64_t step);

}  // namespace pnp
