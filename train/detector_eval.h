// Running a trained detector over a split and scoring it (pnp_eval --config --checkpoint):
//   * every 10 Hz frame of every scene of the split through the detector (no augmentation);
//   * DIR/results_nusc_det.json: the keyframes' detections in the nuScenes submission format
//     (global coordinates; every keyframe present, empty lists included). The detector predicts
//     BEV boxes only: z is the ego's ground plus half a height prior, the height a prior
//     (car 1.6 m), velocity [0, 0] and attribute "vehicle.parked" (they only enter the devkit's
//     TP errors, not its AP);
//   * DIR/metrics.json: the nuScenes detection AP on those keyframes (nusc_eval.h), and the system
//     metrics over every 10 Hz frame on all objects (interpolated labels between keyframes).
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
