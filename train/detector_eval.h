// Running a trained detector over a split and scoring it (pnp_eval --config --checkpoint):
//   * every 10 Hz frame of every scene of the split through the detector (no augmentation);
//   * DIR/results_nusc_det.json: the keyframes' detections in the nuScenes submission format
//     (global coordinates; every keyframe present, empty lists included). The detector predicts
//     BEV boxes only; height, z, velocity and attribute follow Note [Honest results files]
//     (train/nusc_eval.h): the config's height prior, the ground plane, [0, 0], "";
//   * DIR/metrics.json: the nuScenes detection AP on those keyframes (nusc_eval.h), and the system
//     metrics over every 10 Hz frame on all objects (interpolated labels between keyframes), for
//     every class of model.classes.
#pragma once

#include <string>

#include "train/config.h"

namespace pnp {

struct DetectorEvalOptions {
  std::string config_path, checkpoint, out_dir, split;  // split "" = the config's val_split
  bool quiet = false;
};

Json evaluate_detector(const DetectorEvalOptions& options);

}  // namespace pnp
