// The CLEAR-MOT accumulator on hand-worked frames: motmetrics 1.4.0's carry-forward (an object
// re-takes the hypothesis of its last match, even after missed frames and when another is
// nearer), switches, misses, false positives, and the metrics from them.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "train/clear_mot.h"

using namespace pnp;

namespace {
const double kNo = std::numeric_limits<double>::quiet_NaN();  // a pair beyond the gate
}  // namespace

TEST(ClearMot, CarryForwardSwitchMissAndFalsePositive) {
  MotAccumulator acc;
  acc.update({1}, {10}, {0.5});           // frame 0: MATCH 1-10
  acc.update({1}, {}, {});                // frame 1: MISS
  acc.update({1}, {20, 10}, {0.1, 1.0});  // frame 2: 1 re-takes 10 (not the nearer 20): MATCH; 20 is an FP
  EXPECT_EQ(acc.last_matches(), (std::vector<int64_t>{10}));
  acc.update({1}, {20}, {0.3});             // frame 3: 10 is gone: 1 -> 20 is a SWITCH
  EXPECT_TRUE(acc.last_matches().empty());  // a switch is not a MATCH event
  acc.update({}, {30}, {});                 // frame 4: an FP alone
  acc.update({2}, {40}, {kNo});             // frame 5: beyond the gate: a MISS and an FP
  const MotMetrics m = acc.metrics();
  EXPECT_EQ(m.frames, 6);
  EXPECT_EQ(m.objects, 5);  // object 1 in frames 0-3, object 2 in frame 5
  EXPECT_EQ(m.matches, 2);
  EXPECT_EQ(m.switches, 1);
  EXPECT_EQ(m.misses, 2);
  EXPECT_EQ(m.false_positives, 3);
  EXPECT_DOUBLE_EQ(m.recall, 3.0 / 5.0);  // MATCH + SWITCH
  EXPECT_DOUBLE_EQ(m.mota, 0.0);          // 1 - (2 + 1 + 3) / 5, clipped at 0
  // MOTAR: recall of MATCHes r = 2/5; 1 - ((2 + 1 + 3) - (1 - r) 5) / (r 5) = 1 - 3 / 2, clipped at 0.
  EXPECT_DOUBLE_EQ(m.motar, 0.0);
  EXPECT_DOUBLE_EQ(m.motp, (0.5 + 1.0 + 0.3) / 3);
  EXPECT_DOUBLE_EQ(m.faf, 3.0 / 6.0 * 100);
  // Object 1: M, miss, M, S -> one fragmentation, tracked 3/4 (neither MT nor ML); object 2 never
  // tracked (ML). TID: object 1 tracked from its first frame (0 s); LGD: one missed frame (0.5 s);
  // object 2 is left out of both.
  EXPECT_EQ(m.fragmentations, 1);
  EXPECT_EQ(m.mostly_tracked, 0);
  EXPECT_EQ(m.mostly_lost, 1);
  EXPECT_DOUBLE_EQ(m.tid, 0.0);
  EXPECT_DOUBLE_EQ(m.lgd, 0.5);
}

TEST(ClearMot, TheRestAreAssignedByLeastTotalDistanceAndScenesAreApart) {
  MotAccumulator acc;
  // Greedy nearest would pair 1-10 (0.1) and leave 2 with 20 at 1.9; the least total is 1-20 + 2-10.
  acc.update({1, 2}, {10, 20}, {0.1, 0.2, 0.3, 1.9});
  MotMetrics m = acc.metrics();
  EXPECT_EQ(m.matches, 2);
  EXPECT_DOUBLE_EQ(m.motp, (0.2 + 0.3) / 2);
  // A new scene forgets the matches: the same ids there are other objects, no switch.
  acc.next_scene();
  acc.update({1}, {10}, {0.4});
  m = acc.metrics();
  EXPECT_EQ(m.switches, 0);
  EXPECT_EQ(m.matches, 3);
  EXPECT_EQ(m.mostly_tracked, 3);  // 1 and 2 of the first scene, 1 of the second
}
