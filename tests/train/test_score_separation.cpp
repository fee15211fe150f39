// The score separation pnp_eval writes (train/tracking_breakdown.h): the ROC AUC on hand-made
// cases with known answers (perfect, inverted, ties counted half, scikit-learn's documented
// example 0.75, undefined without both kinds), and score_separation's per-box, track-mean and
// observed-only AUCs, one class at a time, on a case worked out by hand.
#include <gtest/gtest.h>

#include <cmath>

#include "train/tracking_breakdown.h"

using namespace pnp;

TEST(ScoreSeparation, RocAucOnCasesWithKnownAnswers) {
  EXPECT_EQ(roc_auc({0.1, 0.2, 0.8, 0.9}, {0, 0, 1, 1}), 1.0);
  EXPECT_EQ(roc_auc({0.1, 0.2, 0.8, 0.9}, {1, 1, 0, 0}), 0.0);
  EXPECT_EQ(roc_auc({0.5, 0.5, 0.5, 0.5}, {0, 1, 0, 1}), 0.5);           // every pair tied: half each
  EXPECT_DOUBLE_EQ(roc_auc({0.1, 0.4, 0.35, 0.8}, {0, 0, 1, 1}), 0.75);  // sklearn.metrics.roc_auc_score's example
  // One positive at 0.3 against negatives at 0.3 (a tie) and 0.1: (0.5 + 1) / 2.
  EXPECT_DOUBLE_EQ(roc_auc({0.3, 0.3, 0.1}, {1, 0, 0}), 0.75);
  EXPECT_TRUE(std::isnan(roc_auc({0.1, 0.9}, {1, 1})));
  EXPECT_TRUE(std::isnan(roc_auc({0.1, 0.9}, {0, 0})));
  EXPECT_TRUE(std::isnan(roc_auc({}, {})));
}

TEST(ScoreSeparation, PerBoxTrackMeanAndObservedAucs) {
  // Track "a": true boxes, tracker scores 0.9 and 0.3 (observed, then coasted); track "b": a
  // false box, tracker score 0.5 (observed). A pedestrian box is not the car's.
  std::vector<ScoredTrackBox> boxes{
      {0, "a", 0.9, 0.8, true, true},
      {0, "a", 0.3, 0.0, false, true},
      {0, "b", 0.5, 0.6, true, false},
      {1, "p", 0.1, 0.1, true, true},
  };
  const auto s = score_separation(boxes, 0);
  EXPECT_EQ(s["boxes"], 3);
  EXPECT_EQ(s["true"], 2);
  // Per box: the false 0.5 is above the true 0.3 and below the true 0.9: 1/2.
  EXPECT_DOUBLE_EQ(s["auc"]["tracker"].get<double>(), 0.5);
  // The track mean: "a" 0.6 on both its boxes, above "b"'s 0.5.
  EXPECT_DOUBLE_EQ(s["auc"]["tracker_track_mean"].get<double>(), 1.0);
  // Detection scores 0.8, 0.0 (coasted) against 0.6: 1/2 per box; means 0.4 against 0.6: 0.
  EXPECT_DOUBLE_EQ(s["auc"]["detection"].get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(s["auc"]["detection_track_mean"].get<double>(), 0.0);
  // Fused 1 - (1 - d)(1 - t): 0.98, 0.3 against 0.8.
  EXPECT_DOUBLE_EQ(s["auc"]["fused"].get<double>(), 0.5);
  // Their track means: "a" 0.64 below "b"'s 0.8 (where the tracker's means give 1).
  EXPECT_DOUBLE_EQ(s["auc"]["fused_track_mean"].get<double>(), 0.0);
  // Observed boxes only: "a"'s first (0.9, true) against "b" (0.5, false).
  EXPECT_EQ(s["observed"]["boxes"], 2);
  EXPECT_EQ(s["observed"]["true"], 1);
  EXPECT_DOUBLE_EQ(s["observed"]["auc"]["tracker"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(s["observed"]["auc"]["detection"].get<double>(), 1.0);
  // The means over the observed boxes alone: "a" 0.8 (its coasted 0.0 left out) against 0.6.
  EXPECT_DOUBLE_EQ(s["observed"]["auc"]["detection_track_mean"].get<double>(), 1.0);
  // The pedestrian alone: one true box, no false one: undefined, written as null.
  EXPECT_TRUE(score_separation(boxes, 1)["auc"]["tracker"].is_null());
}
