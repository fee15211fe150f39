// Training targets and the loss of the w/o-track baseline's forecast header (pnpnet/wo_track.h).
//   Targets: at every positive cell of the detection targets (train/detection_targets.h), the
//   future centres of that cell's ground-truth box relative to its centre now, in metres, for the
//   waypoints its labels annotate; a waypoint the object is not annotated that far ahead
//   (BoxLabel::future_valid 0) has no target and takes no part in the loss (masked).
//   Loss: smooth-l1 (beta 1, as the tracker's forecast loss) averaged over the targets there are;
//   0 when there are none. A template over the scalar: float for training, double for its
//   gradient check.
#pragma once

#include <vector>

#include "autograd/var.h"
#include "data/frames.h"
#include "train/detection_targets.h"

namespace pnp {

struct ForecastTargets {
  int64_t classes = 0, rows = 0, columns = 0, waypoints = 0;
  std::vector<int64_t> index;  // [n] flat positions in the header's output [2 W C, H, W]
  std::vector<double> offset;  // [n] metres: the target at each position
};

ForecastTargets make_forecast_targets(const DetectionTargets& detection, const std::vector<BoxLabel>& labels, int64_t waypoints);

// forecast [1, 2 W C, H, W] (the forecast header's output for one frame) -> a scalar.
template <class T>
Var<T> forecast_loss(const Var<T>& forecast, const ForecastTargets& targets);

}  // namespace pnp
