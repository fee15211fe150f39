// Detection metrics on hand-made cases whose answers are worked out in the comments.
#include <gtest/gtest.h>

#include <cmath>

#include "train/detection_metrics.h"

using namespace pnp;

namespace {
ScoredBox at(int64_t frame, double x, double y, double score = 0, double w = 2, double l = 4, double yaw = 0) {
  return ScoredBox{frame, BevBox{x, y, w, l, yaw}, score};
}
}  // namespace

TEST(NuscDetectionAp, NumpyInterpSemantics) {
  const std::vector<double> xp = {0.0, 0.5, 0.5, 1.0}, fp = {0.2, 0.4, 0.8, 1.0};
  EXPECT_DOUBLE_EQ(numpy_interp(-1, xp, fp, 0), 0.2);  // left = fp[0]
  EXPECT_DOUBLE_EQ(numpy_interp(0.25, xp, fp, 0), 0.3);
  EXPECT_DOUBLE_EQ(numpy_interp(0.5, xp, fp, 0), 0.8);  // a repeated xp: the last of the ties
  EXPECT_DOUBLE_EQ(numpy_interp(0.75, xp, fp, 0), 0.9);
  EXPECT_DOUBLE_EQ(numpy_interp(1.0, xp, fp, 0), 1.0);
  EXPECT_DOUBLE_EQ(numpy_interp(1.5, xp, fp, 0), 0.0);  // right
}

TEST(NuscDetectionAp, PerfectDetectionsGiveOne) {
  const std::vector<ScoredBox> gt = {at(0, 0, 0), at(0, 10, 0), at(1, 5, 5)};
  const std::vector<ScoredBox> pred = {at(0, 0.1, 0, 0.9), at(0, 10, 0.2, 0.8), at(1, 5, 5, 0.7)};
  for (double th : {0.5, 1.0, 2.0, 4.0}) EXPECT_NEAR(nusc_detection_ap(pred, gt, th), 1.0, 1e-12);
}

TEST(NuscDetectionAp, FalsePositiveFirst) {
  // Scores: FP (0.9), TP (0.8), TP (0.7) on 2 GT. Precision/recall points: (0, 0), (0.5, 0.5),
  // (2/3, 1). Resampled: p(r) = r up to 0.5, then 0.5 + (r - 0.5) / 3. AP = [sum_{i=11..50}
  // (i/100 - 0.1) + sum_{i=51..100} (0.4 + (i - 50) / 300)] / 90 / 0.9 = (8.2 + 24.25) / 81.
  const std::vector<ScoredBox> gt = {at(0, 0, 0), at(0, 10, 0)};
  const std::vector<ScoredBox> pred = {at(0, 30, 0, 0.9), at(0, 0, 0, 0.8), at(0, 10, 0, 0.7)};
  EXPECT_NEAR(nusc_detection_ap(pred, gt, 2.0), 32.45 / 81.0, 1e-9);
  const std::vector<double> curve = nusc_precision_curve(pred, gt, 2.0);
  EXPECT_NEAR(curve[0], 0.0, 1e-12);
  EXPECT_NEAR(curve[30], 0.3, 1e-12);
  EXPECT_NEAR(curve[100], 2.0 / 3.0, 1e-12);
}

TEST(NuscDetectionAp, RecallCapAndThresholds) {
  // One of two GT found, precision 1 up to recall 0.5 and 0 beyond: AP = 40 * 0.9 / 90 / 0.9 = 4/9.
  const std::vector<ScoredBox> gt = {at(0, 0, 0), at(0, 20, 0)};
  EXPECT_NEAR(nusc_detection_ap({at(0, 0.3, 0, 0.9)}, gt, 0.5), 4.0 / 9.0, 1e-12);
  // A prediction 0.6 m off: a true positive at 1 m, a false positive at 0.5 m (strict <).
  EXPECT_NEAR(nusc_detection_ap({at(0, 0.6, 0, 0.9)}, gt, 1.0), 4.0 / 9.0, 1e-12);
  EXPECT_EQ(nusc_detection_ap({at(0, 0.6, 0, 0.9)}, gt, 0.5), 0.0);
  EXPECT_EQ(nusc_detection_ap({at(0, 1.0, 0, 0.9)}, gt, 1.0), 0.0);  // exactly at the threshold: not a match
  // Another frame's GT never matches.
  EXPECT_EQ(nusc_detection_ap({at(1, 0, 0, 0.9)}, gt, 4.0), 0.0);
  // No ground truth, no predictions.
  EXPECT_EQ(nusc_detection_ap({at(0, 0, 0, 0.9)}, {}, 4.0), 0.0);
  EXPECT_EQ(nusc_detection_ap({}, gt, 4.0), 0.0);
}

TEST(NuscDetectionAp, NearestUntakenGroundTruth) {
  // GT at x = 0 and x = 1.5. The best prediction (x = 0.8) is 0.8 m from the first and 0.7 m from
  // the second, so it takes x = 1.5; the second prediction (x = 0.2) then takes x = 0. At 1 m both
  // match: AP 1. (Had the first taken x = 0, the second would be 1.3 m from x = 1.5 and miss.)
  const std::vector<ScoredBox> gt = {at(0, 0, 0), at(0, 1.5, 0)};
  EXPECT_NEAR(nusc_detection_ap({at(0, 0.8, 0, 0.9), at(0, 0.2, 0, 0.8)}, gt, 1.0), 1.0, 1e-12);
  // Ties in score: the later prediction goes first (the devkit's reversed sort). The later one
  // (x = 1.4) takes x = 1.5; the earlier (x = 0.1) takes x = 0: both match.
  EXPECT_NEAR(nusc_detection_ap({at(0, 0.1, 0, 0.5), at(0, 1.4, 0, 0.5)}, gt, 0.5), 1.0, 1e-12);
}

TEST(IouAp, HandMadeCases) {
  const std::vector<ScoredBox> gt = {at(0, 0, 0), at(0, 20, 0)};
  // Both found exactly: AP 1, recall 1.
  IouApResult r = iou_ap({at(0, 0, 0, 0.9), at(0, 20, 0, 0.8)}, gt, 0.5);
  EXPECT_NEAR(r.ap, 1.0, 1e-12);
  EXPECT_NEAR(r.max_recall, 1.0, 1e-12);
  // One found: precision 1 at recall points 0 .. 0.5 (51 of 101), maximum recall 0.5.
  r = iou_ap({at(0, 0, 0, 0.9)}, gt, 0.5);
  EXPECT_NEAR(r.ap, 51.0 / 101.0, 1e-12);
  EXPECT_NEAR(r.max_recall, 0.5, 1e-12);
  // Shifted 1 m along its length: IoU 0.6, a hit at 0.5 and a miss at 0.7.
  EXPECT_NEAR(iou_ap({at(0, 1, 0, 0.9)}, gt, 0.5).max_recall, 0.5, 1e-12);
  EXPECT_EQ(iou_ap({at(0, 1, 0, 0.9)}, gt, 0.7).max_recall, 0.0);
  // A false positive ranked first: precision 1/2 then 2/3; the envelope is 2/3 everywhere: AP 2/3.
  r = iou_ap({at(0, 50, 0, 0.95), at(0, 0, 0, 0.9), at(0, 20, 0, 0.8)}, gt, 0.5);
  EXPECT_NEAR(r.ap, 2.0 / 3.0, 1e-12);
  EXPECT_EQ(r.true_positives, 2);
  // A rotated duplicate cannot take an already taken GT.
  r = iou_ap({at(0, 0, 0, 0.9), at(0, 0, 0, 0.8, 2, 4, 0.1)}, {at(0, 0, 0)}, 0.1);
  EXPECT_EQ(r.true_positives, 1);
  EXPECT_NEAR(r.ap, 1.0, 1e-12);
}
