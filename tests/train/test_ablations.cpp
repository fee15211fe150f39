// The Table 4 ablation switches (Note [Ablation switches], pnpnet/online_tracker.h): each removes
// its own module and nothing else, on the whole-loop scenario (tests/common/loop_scenario.h) run
// with and without the switch from the same weights and the same scripted decisions.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <string>

#include "autograd/error.h"
#include "common/loop_scenario.h"

using namespace pnp;
using pnp::testing::Scenario;
using pnp::testing::scenario;
using pnp::testing::script;

namespace {

struct LoopResult {
  std::vector<std::vector<TrackReport>> reports;                 // per frame
  std::vector<std::vector<OnlineTrack<double>>> tracks;          // per frame, after it
  std::vector<std::map<std::string, double>> terms;              // per frame: each loss term's value
  std::vector<std::vector<std::array<double, 2>>> observations;  // per frame: the decoded centres (ego) of frame 1's cells
};

// The scenario's three frames through a model built with `tracker` (weights from `seed`), its
// decisions scripted by `script_log` and the rest recorded.
LoopResult run_scenario(const Scenario& s, const TrackerConfig& tracker, void (*script_log)(DecisionLog&) = script, uint64_t seed = 5) {
  Rng rng(seed);
  PnPNet<double> model(s.backbone, s.header, tracker, rng);
  DecisionLog log(DecisionLog::Mode::Record);
  script_log(log);
  OnlineTracker<double> online(model, s.grid, DecodeConfig{}, pnp::testing::iou_ranking(), 0.5);
  LoopResult r;
  for (size_t t = 0; t < s.frames.size(); ++t) {
    TrackerFrame f = s.frames[t];
    f.labels = &s.labels[t];
    const DetectorOutput<double> out = model.forward_with_features(s.voxels[t], true);
    r.reports.push_back(online.step(out, f, &log));
    r.tracks.push_back(online.tracks());
    std::map<std::string, double> terms;
    for (const auto& [name, term] : online.losses()) terms[name] = term.item();
    r.terms.push_back(terms);
    std::vector<std::array<double, 2>> centres;
    for (const auto& [row, column] : std::vector<std::array<int64_t, 2>>{{2, 2}, {5, 5}}) {  // frame 1's scripted cells
      const Detection d = decode_cell(out.header.value(), s.grid, 0, row, column);
      centres.push_back({d.box.x, d.box.y});
    }
    r.observations.push_back(centres);
  }
  return r;
}

double sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

const TrackReport& report_of(const std::vector<TrackReport>& reports, int64_t id) {
  for (const TrackReport& r : reports)
    if (r.id == id) return r;
  throw Error("no report of track " + std::to_string(id));
}

}  // namespace

TEST(Ablations, WithoutRescoringATrackKeepsItsObservationsScoreAndNothingElseMoves) {
  const Scenario s = scenario();
  TrackerConfig off = s.tracker;
  off.rescore = false;
  const LoopResult full = run_scenario(s, s.tracker), ablated = run_scenario(s, off);
  for (size_t t = 0; t < 3; ++t) {
    ASSERT_EQ(full.reports[t].size(), ablated.reports[t].size());
    for (size_t k = 0; k < ablated.reports[t].size(); ++k) {
      const TrackReport &a = ablated.reports[t][k], &f = full.reports[t][k];
      const OnlineTrack<double>& track = ablated.tracks[t][k];
      EXPECT_NEAR(a.score, sigmoid(track.waypoints.back().logit.item()), 1e-12);  // the header's, at the observation
      EXPECT_GT(std::abs(a.score - f.score), 1e-6);                               // MLP_refine's score moved it in the full model
      EXPECT_EQ(a.box_ego.x, f.box_ego.x);                                        // refinement offsets and forecasts as before
      EXPECT_EQ(a.box_ego.y, f.box_ego.y);
      EXPECT_EQ(a.forecast_ego, f.forecast_ego);
    }
    EXPECT_EQ(ablated.terms[t].at("refine_score"), 0.0);
    for (const char* name : {"affinity", "sot", "refine_reg", "predict"}) EXPECT_EQ(ablated.terms[t].at(name), full.terms[t].at(name));
  }
  EXPECT_GT(full.terms[1].at("refine_score"), 0.0);
}

TEST(Ablations, WithoutRefinementNoOffsetIsAppliedAndTheScoresStay) {
  const Scenario s = scenario();
  TrackerConfig off = s.tracker;
  off.refine_offsets = false;
  const LoopResult full = run_scenario(s, s.tracker), ablated = run_scenario(s, off);
  // Frame 1: the two newborns sit at their detections' decoded centres; the full model moved them.
  ASSERT_EQ(ablated.reports[0].size(), 2u);
  for (size_t k = 0; k < 2; ++k) {
    EXPECT_NEAR(ablated.reports[0][k].box_ego.x, ablated.observations[0][k][0], 1e-12);
    EXPECT_NEAR(ablated.reports[0][k].box_ego.y, ablated.observations[0][k][1], 1e-12);
    EXPECT_GT(std::hypot(full.reports[0][k].box_ego.x - ablated.reports[0][k].box_ego.x,
                         full.reports[0][k].box_ego.y - ablated.reports[0][k].box_ego.y),
              1e-6);
    EXPECT_EQ(ablated.reports[0][k].score, full.reports[0][k].score);  // the score comes before the offsets
  }
  for (size_t t = 0; t < 3; ++t) EXPECT_EQ(ablated.terms[t].at("refine_reg"), 0.0);
  EXPECT_EQ(ablated.terms[0].at("refine_score"), full.terms[0].at("refine_score"));
  EXPECT_GT(full.terms[0].at("refine_reg"), 0.0);
}

TEST(Ablations, WithoutTheMotionFeatureMergeReadsTheMapAlone) {
  const Scenario s = scenario();
  TrackerConfig off = s.tracker;
  off.motion_feature = false;
  Rng rng_full(5), rng_off(5);
  PnPNet<double> full(s.backbone, s.header, s.tracker, rng_full), ablated(s.backbone, s.header, off, rng_off);
  // The same parameters but MLP_merge's first layer, which loses its 6 velocity inputs.
  const auto pf = full.named_parameters(), pa = ablated.named_parameters();
  ASSERT_EQ(pf.size(), pa.size());
  for (size_t k = 0; k < pf.size(); ++k) {
    ASSERT_EQ(pf[k].first, pa[k].first);
    Shape expected = pf[k].second->value().shape();
    if (pf[k].first == "tracking.merge.fc0.weight") expected[1] -= kVelocityFeatures;
    EXPECT_EQ(pa[k].second->value().shape(), expected) << pf[k].first;
  }
  // The ego's motion no longer reaches anything: another ego velocity gives the same tracks.
  Scenario moved = s;
  for (TrackerFrame& f : moved.frames) f.ego_vx += 2, f.ego_yaw_rate -= 0.3;
  const LoopResult a = run_scenario(s, off), b = run_scenario(moved, off), c = run_scenario(s, s.tracker),
                   d = run_scenario(moved, s.tracker);
  for (size_t t = 0; t < 3; ++t)
    for (size_t k = 0; k < a.reports[t].size(); ++k) {
      EXPECT_EQ(a.reports[t][k].score, b.reports[t][k].score);
      EXPECT_EQ(a.reports[t][k].forecast_ego, b.reports[t][k].forecast_ego);
    }
  EXPECT_NE(c.reports[0][0].score, d.reports[0][0].score);  // with the switch on it does
}

namespace {

// The scenario with object B detected again at frame 3 and matched to its track (tracks in
// order: A, then B waiting without SOT).
void script_rematch(DecisionLog& log) {
  script(log);
  log.script(2, "detections", {0, 2, 4, 0, 5, 5});
  log.script(2, "assignment", {0, 1});
}

// The same without SOT: frame 2 keeps A alone (B waits, unranked).
void script_rematch_without_sot(DecisionLog& log) {
  script_rematch(log);
  log.script(1, "keep", {0});
}

}  // namespace

TEST(Ablations, WithoutSotAnUnmatchedTrackWaitsForALaterMatchWithItsHistory) {
  Scenario s = scenario();
  s.tracker.max_sot_frames = 2;
  TrackerConfig off = s.tracker;
  off.single_object_tracking = false;
  const LoopResult full = run_scenario(s, s.tracker, script_rematch), ablated = run_scenario(s, off, script_rematch_without_sot);
  ASSERT_EQ(ablated.reports[0].size(), 2u);
  const int64_t a_id = ablated.reports[0][0].id, b_id = ablated.reports[0][1].id;
  // Frame 2: B is unmatched; with SOT it goes on, without it is neither continued nor reported.
  ASSERT_EQ(full.reports[1].size(), 2u);
  EXPECT_TRUE(report_of(full.reports[1], b_id).from_sot);
  ASSERT_EQ(ablated.reports[1].size(), 1u);
  EXPECT_EQ(ablated.reports[1][0].id, a_id);
  EXPECT_EQ(ablated.terms[1].at("sot"), 0.0);
  EXPECT_GT(full.terms[1].at("sot"), 0.0);
  // A's frame is the full model's: the other module's choices do not reach it.
  EXPECT_EQ(ablated.reports[1][0].box_ego.x, report_of(full.reports[1], a_id).box_ego.x);
  EXPECT_EQ(ablated.reports[1][0].score, report_of(full.reports[1], a_id).score);
  // Frame 3: B is matched again under its id, its waypoints frames 1 and 3.
  ASSERT_EQ(ablated.reports[2].size(), 2u);
  const TrackReport& b = report_of(ablated.reports[2], b_id);
  EXPECT_FALSE(b.from_sot);
  EXPECT_EQ(b.length, 2);
  for (const OnlineTrack<double>& t : ablated.tracks[2])
    if (t.id == b_id) {
      ASSERT_EQ(t.waypoints.size(), 2u);
      EXPECT_EQ(t.waypoints[0].frame, 0);
      EXPECT_EQ(t.waypoints[1].frame, 2);
      // Its velocity is over the 0.2 s between its two positions, not over one frame step.
      const BevBox before = s.frames[2].to_world.inverse().apply(t.waypoints[0].box);
      EXPECT_NEAR(b.vx_ego, (b.box_ego.x - before.x) / 0.2, 1e-9);
      EXPECT_NEAR(b.vy_ego, (b.box_ego.y - before.y) / 0.2, 1e-9);
    }
}

// The waiting track B (unmatched at frames 2 and 3 of the original script) ends after more than
// max_sot_frames frames without a match, or when its last waypoint leaves the feature memory.
TEST(Ablations, WithoutSotAWaitingTrackEndsByTheDeathRuleOrTheMemory) {
  auto waiting_after = [](const Scenario& s) {
    Rng rng(5);
    PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
    DecisionLog log(DecisionLog::Mode::Record);
    script(log);
    log.script(1, "keep", {0});
    OnlineTracker<double> online(model, s.grid, DecodeConfig{}, pnp::testing::iou_ranking(), 0.5);
    std::vector<size_t> waiting;
    for (size_t t = 0; t < 3; ++t) {
      TrackerFrame f = s.frames[t];
      f.labels = &s.labels[t];
      online.step(model.forward_with_features(s.voxels[t], true), f, &log);
      waiting.push_back(online.waiting().size());
      for (const OnlineTrack<double>& w : online.waiting()) EXPECT_EQ(w.sot_run, int64_t(t));  // frames without a match
    }
    return waiting;
  };
  Scenario s = scenario();
  s.tracker.single_object_tracking = false;
  s.tracker.max_sot_frames = 1;
  EXPECT_EQ(waiting_after(s), (std::vector<size_t>{0, 1, 0}));
  s.tracker.max_sot_frames = 2;
  EXPECT_EQ(waiting_after(s), (std::vector<size_t>{0, 1, 1}));
  s.tracker.max_sot_frames = 10, s.tracker.track_length = 1, s.tracker.feature_memory = 2, s.tracker.heads.refine_waypoints = 1;
  EXPECT_EQ(waiting_after(s), (std::vector<size_t>{0, 1, 0}));  // frame 1's waypoint is out of the memory at frame 4
}
