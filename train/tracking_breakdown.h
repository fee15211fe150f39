// What costs a tracker AMOTA: every false positive, identity switch and miss of the devkit's
// CLEAR-MOT matching (train/nusc_tracking.h) put down to one cause, read off the ground truth and
// the submitted tracks alone, so that it applies to any results file and to every tracker alike.
//
// Note [Tracking error causes]
//   At a score threshold (the devkit's boxes with the track-mean score >= it), scene by scene in
//   time order, with the matching's events (2 m centre distance):
//   false positives, the first that applies:
//     duplicate              a ground-truth box within 2 m of it is matched to another track;
//     off_object             its track's last matched object is in this frame, more than 2 m away
//                            (or, a track not matched yet, an unmatched object lies within 4 m);
//     object_without_points  its object (the last matched, or one within 2 m) is annotated here
//                            but has no LiDAR point, so the devkit has no box for it;
//     past_object            its track was matched before and its object is gone (left the range
//                            or the scene): a track kept past its object;
//     false_track            its track is never matched in the scene (born from false detections);
//     before_object          its track is matched only later in the scene.
//   identity switches (object o taken from track a by track b):
//     swap                   b was last matched to another object (a wrong match, or a track
//                            drifting from one car onto another);
//     duplicate_took_over    a is in this frame or comes back later: two tracks on one object;
//     replaced               a has ended, and b was born before a ended (a duplicate that outlived
//                            it, as when track NMS deletes the older of two tracks);
//     reborn                 a has ended and b was born after it: the object's track was lost and
//                            started again.
//   misses:
//     below_threshold        a submitted box within 2 m is below this threshold (its track's score);
//     taken_by_another       a box within 2 m is matched to another object;
//     never_tracked          the object is matched in no frame of the scene (not detected, or
//                            not as a track with a high enough score);
//     not_yet_tracked        matched only in later frames (a late start);
//     track_lost             matched before, not now (a track ended, or left it).
//   The counts of each kind sum to the devkit's FP, IDS and FN at that threshold (tested).
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "train/nusc_tracking_frames.h"

namespace pnp {

struct ErrorCauses {
  std::map<std::string, int64_t> fp, ids, fn;  // cause -> count
  void add(const ErrorCauses& other, int64_t times = 1);
};

// Every error of class `cls` at `threshold` (NaN: every box) put down to its cause.
ErrorCauses tracking_error_causes(const std::vector<SceneTracks>& scenes, int32_t cls, double threshold, double max_distance_m);

// {"fp": {cause: n, ..., "total": n}, "ids": {...}, "fn": {...}}; every cause present, 0 included.
nlohmann::ordered_json error_causes_json(const ErrorCauses& causes);

// The area under the ROC curve of `scores` separating the positives from the rest (the
// Mann-Whitney statistic, ties counted half); NaN without both kinds.
double roc_auc(const std::vector<double>& scores, const std::vector<uint8_t>& positive);

// Note [Submitted track score]'s "fused": CBMOT's 1 - (1 - s_det)(1 - s_tracker).
inline double fused_score(double detection, double tracker) { return 1 - (1 - detection) * (1 - tracker); }

// A track's box at a keyframe with the scores it could be submitted with (pnp_eval).
struct ScoredTrackBox {
  int32_t class_index = 0;
  std::string track;                  // scene-unique track id
  double tracker = 0, detection = 0;  // Note [Submitted track score]
  bool observed = false;              // updated by a detection (submitted unless results.submit_coasted_tracks)
  bool truth = false;                 // within 2 m of a ground-truth box of its class with LiDAR points
};

// How well each score a tracker could submit separates its true boxes from its false ones (ROC
// AUC): per box the tracker's, the detection's and the fused score, and each as its track's mean
// (what the devkit ranks by); over every kept box and over the submitted (observed) ones:
// {"boxes", "true", "auc": {...}, "observed": {"boxes", "true", "auc": {...}}}.
nlohmann::ordered_json score_separation(const std::vector<ScoredTrackBox>& boxes, int32_t class_index);

}  // namespace pnp
