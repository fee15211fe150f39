// Run configurations (configs/*.json) for pnp_train and pnp_eval. A config is checked against the
// defaults below before anything runs: a key the defaults do not have, or a value of another type
// (an integer where an integer is expected, a number, string, bool, list or object), stops with
// one message naming the file and the key's path. Keys left out take their default; the merged
// config is what RUN_DIR/config.json records.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "data/clips.h"
#include "pnpnet/backbone.h"
#include "pnpnet/detection.h"
#include "train/detection_targets.h"

namespace pnp {

using Json = nlohmann::ordered_json;

// Every key with its default (the synthetic detection config).
Json default_detection_config();

// Reads `path`, checks it against the defaults and merges it over them.
Json load_config(const std::string& path);
// The same on an in-memory object (`where` names it in messages).
Json merge_config(const Json& user, const std::string& where);

// The typed pieces of a (merged) config.
struct DetectionRunConfig {
  std::string dataroot, version, train_split, val_split, cache;
  int64_t synth_scenes = 0;
  uint64_t synth_seed = 0;
  FrameConfig frames;
  LoaderConfig loader;
  std::vector<std::string> classes;
  BackboneConfig backbone;
  HeaderConfig header;
  TargetConfig targets;
  DetectionLossConfig loss;
  DecodeConfig decode;
  // train
  int64_t steps = 0, clip_length = 1, log_every = 10, checkpoint_every = 500;
  double lr = 1e-3, lr_decay = 0.1, grad_clip = 10;
  std::vector<double> lr_milestones;
  int64_t warmup_steps = 0;
  uint64_t seed = 0;
  AugmentConfig augment;
};

// Relative dataroots are relative to the working directory (as PyTorch configs are).
DetectionRunConfig detection_run_config(const Json& config);

}  // namespace pnp
