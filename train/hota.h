// HOTA (Luiten et al., "HOTA: A Higher Order Metric for Evaluating Multi-Object Tracking", IJCV
// 2020) as TrackEval computes it (trackeval/metrics/hota.py; ../shared/docs/hota.md), on the
// frames of the nuScenes tracking evaluation.
//
// Note [HOTA on nuScenes frames]
//   * which boxes: the devkit's (train/nusc_tracking.h): every keyframe of a scene in time order,
//     ground truth with points within the class range, predictions within it, each prediction's
//     score its track's mean and both sides interpolated over a track's missing keyframes. HOTA
//     has no score threshold: every submitted box counts (decision: the same frames AMOTA sees,
//     at no threshold, as TrackEval's nuScenes converter feeds it);
//   * similarity: sim = max(0, 1 - d / 2 m), d the x-y centre distance (TrackEval's distance
//     similarity with zero_distance 2), so sim >= alpha means d <= 2 (1 - alpha): at alpha -> 0 the
//     devkit's 2 m gate (decision);
//   * per scene and class: alpha in 0.05, 0.10, ..., 0.95; the global alignment from a first pass,
//     per frame a Hungarian match maximising alignment x similarity, TP at sim >= alpha;
//   * over scenes: TP, FN, FP summed, AssA / AssRe / AssPr / LocA weighted by TP, the rest
//     recomputed; reported values are the means over the 19 alphas, *0 the values at 0.05.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace pnp {

// One box of a frame for HOTA: its id within the sequence and its x-y centre.
struct HotaBox {
  int64_t id = 0;
  double x = 0, y = 0;
};
struct HotaFrame {
  std::vector<HotaBox> gt, pred;
};
using HotaSequence = std::vector<HotaFrame>;  // frames in time order

constexpr int kHotaAlphas = 19;

// The sums of one sequence (or of several, combined), per alpha.
struct HotaCounts {
  std::array<double, kHotaAlphas> tp{}, fn{}, fp{};
  std::array<double, kHotaAlphas> ass_a{}, ass_re{}, ass_pr{}, loc_a{};  // per sequence: values; combined: TP-weighted sums until finished
};

struct HotaMetrics {
  double hota = 0, det_a = 0, ass_a = 0, loc_a = 0, det_re = 0, det_pr = 0, ass_re = 0, ass_pr = 0;
  double hota0 = 0, loc_a0 = 0;             // at alpha 0.05
  int64_t tp = 0, fn = 0, fp = 0;           // at alpha 0.5
  std::array<double, kHotaAlphas> curve{};  // HOTA per alpha
};

double hota_alpha(int k);  // the k-th alpha, 0.05 (k + 1)

// One sequence's counts and association scores (TrackEval's HOTA.eval_sequence).
HotaCounts hota_sequence(const HotaSequence& sequence, double zero_distance_m = 2.0);
// Sequences combined as TrackEval's combine_sequences does, and the final means.
HotaMetrics hota_combine(const std::vector<HotaCounts>& sequences);

}  // namespace pnp
