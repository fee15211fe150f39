// The frames the nuScenes tracking evaluation scores (train/nusc_tracking.h), loaded once and
// shared by its metrics: the devkit's CLEAR-MOT ones, HOTA (train/hota.h) and the error
// breakdown (train/tracking_breakdown.h).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "data/nuscenes.h"
#include "train/nusc_tracking.h"

namespace pnp {

// A box as the metrics see it: its centre, score, track id (interned) and tracking class.
struct MetricBox {
  double x = 0, y = 0, score = -1;
  int64_t id = 0;
  int32_t cls = 0;  // into tracking_names()
};
using MetricFrames = std::vector<std::vector<MetricBox>>;  // a scene's keyframes in time order

struct SceneTracks {
  std::string name;
  std::vector<int64_t> timestamps;
  MetricFrames gt, pred;  // filtered, scored and interpolated as the devkit does
  // Annotations the devkit drops for having no LiDAR or radar point (in range, not in a rack; not
  // interpolated): objects a tracker may still follow (the breakdown's "object without points").
  MetricFrames hidden;
};

int32_t tracking_class(const std::string& name);  // into tracking_names()

// Ground truth and predictions of every scene, filtered, scored and interpolated as the devkit does.
std::vector<SceneTracks> load_tracks(const NuScenes& ns, const std::vector<Row>& scenes, const TrackingResults& results,
                                     const TrackingEvalConfig& config);

class MotAccumulator;

// One keyframe of one class as the devkit's matching sees it, in buffers a caller reuses.
struct KeyframeMatch {
  std::vector<const MetricBox*> gt, pred;  // the class's boxes; predictions at the threshold
  std::vector<int64_t> objects, hypotheses;
  std::vector<double> distances;  // [gt, pred], NaN at or beyond the match distance
};

// Keyframe `frame` of `scene`, class `cls`, the predictions with score >= `threshold` (NaN: all),
// through `acc` (train/clear_mot.h); false, with `acc` untouched, for a frame with neither ground
// truth nor predictions (the devkit skips it).
bool match_keyframe(MotAccumulator& acc, const SceneTracks& scene, size_t frame, int32_t cls, double threshold, double max_distance,
                    KeyframeMatch& m);

// sklearn's euclidean_distances of two centres, as the devkit computes them: sqrt(max(0, -2 g.p + |g|^2 + |p|^2)).
double devkit_distance(const MetricBox& g, const MetricBox& p);

}  // namespace pnp
