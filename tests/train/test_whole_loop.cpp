// The whole online loop of PnPNet, gradient-checked in double (Note [Recorded decisions]): a tiny
// model (8 x 8 output grid, widths of 4, T = 3, T0 = 2) over 3 frames scripted to hold a birth
// (frame 1: two newborns), a match (frames 2 and 3), a single-object-tracking step (frame 2) and a
// death (frame 3: a second SOT frame past max_sot_frames = 1). The loss is the sum of every
// term: detection, affinity, SOT, score ranking, waypoint regression, forecasting. The tiny grid
// has fewer cells than min_negatives, so the detection loss uses every negative (no mining to
// record). Also: the frame-3 affinity loss reaches frame 1's backbone pass through the memories,
// and with only the last backbone pass on the tape (train.tape_frames = 1) the header and the
// tracking heads still get the whole loop's gradient. A fresh model forecasts constant velocity.
// And the losses' rules: an SOT step has no positive for an object outside its disc, waypoint
// regression pulls each waypoint to the object it stood for at its own frame, the "true_track"
// score target pairs true with false tracks; and Note [Track continuity]'s switches: a newborn on
// a track continued by SOT is merged into it (gradient-checked too), the track NMS can prefer
// the older track; a forecast from a detached origin moves no position; and the whole loop
// gradient-checked once more with the default switches (the true_track score target with a false track);
// a false detection's affinity term (tracking_loss.false_detections "newborn"), gradient-checked;
// the refined score by binary cross-entropy (tracking_loss.score_loss "bce"), gradient-checked;
// the score off the trajectory feature (tracking.score_feature_detached).
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <map>

#include "autograd/autograd.h"
#include "autograd/gradcheck.h"
#include "common/loop_scenario.h"
#include "pnpnet/online_tracker.h"
#include "train/detection_targets.h"

using namespace pnp;
using pnp::testing::iou_ranking;
using pnp::testing::Scenario;
using pnp::testing::scenario;
using pnp::testing::script;

namespace {

struct LoopRun {
  Var<double> total;                        // every loss term of the three frames
  Var<double> last_affinity;                // frame 3's affinity term
  std::vector<size_t> live_tracks;          // after each frame
  std::map<std::string, double> term_sums;  // each term's value summed over the frames
};

// The three frames; `on_tape[t]` says whether frame t's backbone pass keeps its tape (the header
// always does, as in training with train.tape_frames), and
// `feature_shift[t]` (when defined) is added to frame t's F_bev (a probe of the gradient there).
LoopRun run_loop(PnPNet<double>& model, const Scenario& s, DecisionLog& log, const std::vector<bool>& on_tape = {true, true, true},
                 const std::vector<Var<double>>& feature_shift = {}, const TrackingLossConfig& loss = iou_ranking()) {
  OnlineTracker<double> tracker(model, s.grid, DecodeConfig{}, loss, 0.5);
  LoopRun run;
  for (size_t t = 0; t < 3; ++t) {
    DetectorOutput<double> out = model.forward_with_features(s.voxels[t], on_tape[t]);  // as train.tape_frames runs it
    if (t < feature_shift.size() && feature_shift[t].defined()) out.features = out.features + feature_shift[t];
    TrackerFrame f = s.frames[t];
    f.labels = &s.labels[t];
    tracker.step(out, f, &log);
    const DetectionTargets targets = make_detection_targets(s.labels[t], s.grid, 1, TargetConfig{});
    Var<double> frame_total = detection_loss(out.header, targets).total;
    for (const auto& [name, term] : tracker.losses()) {
      frame_total = frame_total + term;
      run.term_sums[name] += std::abs(term.item());
      if (t == 2 && name == "affinity") run.last_affinity = term;
    }
    run.total = run.total.defined() ? run.total + frame_total : frame_total;
    run.live_tracks.push_back(tracker.tracks().size());
  }
  return run;
}

// Every parameter of the model against finite differences through the whole loop (random
// projections v^T J u per parameter tensor), the decisions replayed from `log`.
GradcheckResult whole_loop_gradcheck(const std::string& name, PnPNet<double>& model, const Scenario& s, DecisionLog& log,
                                     const TrackingLossConfig& loss) {
  std::vector<std::pair<std::string, Var<double>*>> params = model.named_parameters();
  std::vector<Tensor<double>> inputs;
  GradcheckOptions options;
  options.max_full = 0;
  options.projections = 2;
  for (auto& [param_name, p] : params) inputs.push_back(p->value().clone()), options.input_names.push_back(param_name);
  return gradcheck(
      name,
      [&](const std::vector<Var<double>>& v) {
        for (size_t i = 0; i < params.size(); ++i) *params[i].second = v[i];
        return run_loop(model, s, log, {true, true, true}, {}, loss).total;
      },
      inputs, options);
}

// The scenario's decisions: scripted, the rest recorded on a first pass; ready to replay.
DecisionLog recorded(PnPNet<double>& model, const Scenario& s) {
  DecisionLog log(DecisionLog::Mode::Record);
  script(log);
  run_loop(model, s, log);
  log.set_mode(DecisionLog::Mode::Replay);
  return log;
}

// The scenario's first frame (two newborns) through a fresh model drawn from `seed`, trained with
// `loss`: its decisions scripted and recorded, then ready to replay.
struct FirstFrame {
  Rng rng;
  PnPNet<double> model;
  DecisionLog log{DecisionLog::Mode::Record};
  OnlineTracker<double> tracker;
  FirstFrame(const Scenario& s, const TrackingLossConfig& loss, uint64_t seed)
      : rng(seed), model(s.backbone, s.header, s.tracker, rng), tracker(model, s.grid, DecodeConfig{}, loss, 0.5) {
    script(log);
    TrackerFrame f = s.frames[0];
    f.labels = &s.labels[0];
    tracker.step(model.forward_with_features(s.voxels[0], true), f, &log);
    log.set_mode(DecisionLog::Mode::Replay);
  }
};

}  // namespace

TEST(OnlineTracker, WholeLoopScenarioHasABirthAMatchAnSotStepAndADeath) {
  const Scenario s = scenario();
  Rng rng(1);
  PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
  DecisionLog log(DecisionLog::Mode::Record);
  script(log);
  const LoopRun run = run_loop(model, s, log);
  EXPECT_EQ(run.live_tracks, (std::vector<size_t>{2, 2, 1}));
  EXPECT_TRUE(log.has(1, "sot") && log.has(2, "sot") && log.has(1, "sot_candidates") && log.has(1, "pairs"));
  for (const char* name : {"identities", "affinity_active", "sot_positive"}) EXPECT_TRUE(log.has(2, name)) << name;
  EXPECT_TRUE(log.has(1, "score_pairs") && log.has(1, "score_active"));
  // Every loss term takes part: none is 0 over all three frames.
  for (const char* name : {"affinity", "sot", "refine_score", "refine_reg", "predict"}) EXPECT_GT(run.term_sums.at(name), 0.0) << name;
  EXPECT_TRUE(std::isfinite(run.total.item()));
}

// Note [Forecast on velocity]: with the output layers at zero, a track's forecast is its current
// position moved on at the least-squares velocity of its positions (over frames 1-3: (p3 - p1) / 0.2 s).
TEST(OnlineTracker, AFreshModelForecastsConstantVelocity) {
  Scenario s = scenario();
  s.tracker.heads.zero_init_outputs = true, s.tracker.forecast_velocity_frames = 10;
  Rng rng(3);
  PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
  DecisionLog log(DecisionLog::Mode::Record);
  script(log);
  OnlineTracker<double> tracker(model, s.grid, DecodeConfig{}, TrackingLossConfig{}, 0.5);
  std::vector<TrackReport> reports;
  for (size_t t = 0; t < 3; ++t) {
    TrackerFrame f = s.frames[t];
    f.labels = &s.labels[t];
    reports = tracker.step(model.forward_with_features(s.voxels[t], true), f, &log);
  }
  ASSERT_EQ(reports.size(), 1u);
  const OnlineTrack<double>& track = tracker.tracks().front();
  ASSERT_EQ(track.waypoints.size(), 3u);
  const Pose2 to_ego = s.frames[2].to_world.inverse();
  const BevBox first = to_ego.apply(track.waypoints[0].box), last = to_ego.apply(track.waypoints[2].box);
  const double vx = (last.x - first.x) / 0.2, vy = (last.y - first.y) / 0.2;
  EXPECT_GT(std::hypot(vx, vy), 4.0);  // the scripted detections move about a cell per frame
  const TrackReport& r = reports.front();
  ASSERT_EQ(r.forecast_ego.size(), 2u);
  for (size_t k = 0; k < 2; ++k) {
    EXPECT_NEAR(r.forecast_ego[k][0], r.box_ego.x + vx * 0.5 * double(k + 1), 1e-9);
    EXPECT_NEAR(r.forecast_ego[k][1], r.box_ego.y + vy * 0.5 * double(k + 1), 1e-9);
  }
}

TEST(OnlineTracker, WholeLoopGradientInDouble) {
  const Scenario s = scenario();
  Rng rng(2);
  PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
  DecisionLog log = recorded(model, s);

  std::vector<std::pair<std::string, Var<double>*>> params = model.named_parameters();
  std::vector<Tensor<double>> inputs;
  GradcheckOptions options;
  options.max_full = 0;  // random projections v^T J u for every parameter tensor
  options.projections = 2;
  std::vector<std::string> groups;
  for (auto& [name, p] : params) {
    inputs.push_back(p->value().clone());
    options.input_names.push_back(name);
    const std::string group = name.substr(0, name.find('.', name.find('.') + 1));
    if (groups.empty() || groups.back() != group) groups.push_back(group);
  }
  // Every part of the model is among the inputs.
  for (const char* group : {"backbone.stem1", "header.output", "tracking.merge", "tracking.lstm", "tracking.pair", "tracking.unary",
                            "tracking.refine", "tracking.predict"}) {
    bool found = false;
    for (const std::string& g : groups) found |= g.rfind(group, 0) == 0;
    EXPECT_TRUE(found) << group;
  }
  const GradcheckResult r = gradcheck(
      "whole loop",
      [&](const std::vector<Var<double>>& v) {
        for (size_t i = 0; i < params.size(); ++i) *params[i].second = v[i];
        return run_loop(model, s, log).total;
      },
      inputs, options);
  EXPECT_TRUE(r.ok) << r.message;
  EXPECT_GT(r.comparisons, int64_t(params.size()));
}

// train.tape_frames = 1: frames 1 and 2 run their backbone off the tape, so the backbone's
// gradient is cut there on purpose (the next test measures exactly what is cut); every other
// parameter (header, tracking heads) still gets the whole loop's gradient.
TEST(OnlineTracker, WholeLoopGradientWithOnlyTheLastBackbonePassOnTheTape) {
  const Scenario s = scenario();
  Rng rng(4);
  PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
  DecisionLog log = recorded(model, s);
  std::vector<Var<double>*> params;
  std::vector<Tensor<double>> inputs;
  GradcheckOptions options;
  options.max_full = 0;
  options.projections = 2;
  for (auto& [name, p] : model.named_parameters())
    if (name.rfind("backbone.", 0) != 0) params.push_back(p), inputs.push_back(p->value().clone()), options.input_names.push_back(name);
  const GradcheckResult r = gradcheck(
      "whole loop, tape_frames 1",
      [&](const std::vector<Var<double>>& v) {
        for (size_t i = 0; i < params.size(); ++i) *params[i] = v[i];
        return run_loop(model, s, log, {false, false, true}).total;
      },
      inputs, options);
  EXPECT_TRUE(r.ok) << r.message;
}

TEST(OnlineTracker, WholeLoopAffinityReachesTheFirstFramesBackbonePass) {
  const Scenario s = scenario();
  Rng rng(3);
  PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
  DecisionLog log = recorded(model, s);
  // A zero probe on frame 1's F_bev: its gradient is what reaches frame 1's backbone pass.
  const Var<double> probe(Tensor<double>::zeros({1, 8, 8, 4}), true);  // F_bev is channels-last
  const LoopRun all = run_loop(model, s, log, {true, true, true}, {probe});
  all.last_affinity.backward();
  double reach = 0;
  for (int64_t i = 0; i < probe.grad().numel(); ++i) reach += std::abs(probe.grad().data()[i]);
  EXPECT_GT(reach, 0.0);
  // Through the backbone's weights. The passes' gradients add: with frames {1, 3} on the tape
  // the backbone receives frame 1's part (nonzero: the reach) plus frame 3's own part, which is all
  // it receives when only the last frame keeps its pass.
  auto backbone_gradient = [&](const std::vector<bool>& on_tape) {
    for (Var<double>* p : model.parameters()) p->zero_grad();
    run_loop(model, s, log, on_tape).last_affinity.backward();
    std::vector<double> g;
    for (auto& [name, p] : model.named_parameters())
      if (name.rfind("backbone.", 0) == 0)
        for (int64_t i = 0; i < p->value().numel(); ++i) g.push_back(p->has_grad() ? p->grad().data()[i] : 0.0);
    return g;
  };
  const std::vector<double> first = backbone_gradient({true, false, false}), last = backbone_gradient({false, false, true}),
                            both = backbone_gradient({true, false, true});
  double first_norm = 0, worst = 0;
  for (size_t i = 0; i < first.size(); ++i) {
    first_norm += std::abs(first[i]);
    worst = std::max(worst, std::abs(both[i] - first[i] - last[i]));
  }
  EXPECT_GT(first_norm, 0.0);  // frame 1's pass gets a gradient from frame 3's affinity
  EXPECT_LT(worst, 1e-12);     // and keeping only the last pass drops exactly that part
}

// Note [Positions on the tape]: an object outside the disc single-object tracking searched gives
// that track no SOT positive (before, the nearest cell was taught as if it lay on the object).
TEST(OnlineTracker, AnObjectOutsideTheSotDiscGivesNoPositive) {
  auto positives = [](const Scenario& s) {
    Rng rng(1);
    PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
    DecisionLog log = recorded(model, s);
    return log.decide(1, "sot_positive", [] { return std::vector<int64_t>{}; });  // track B's SOT step at frame 2
  };
  Scenario s = scenario();
  const std::vector<int64_t> near = positives(s);
  ASSERT_EQ(near.size(), 1u);
  EXPECT_GE(near[0], 0);
  for (BoxLabel& b : s.labels[1])
    if (b.instance == 101) b.x += 6.0;  // B's ground truth 6 m away: beyond 110 km/h x 0.1 s
  EXPECT_EQ(positives(s), std::vector<int64_t>{-1});
}

// Note [Positions on the tape]: after a switch (frame 3's detection of A taken for B), the
// waypoint regression pulls each waypoint to the object it stood for at its own frame (frame 2's
// to A), not every waypoint to the track's current identity.
TEST(OnlineTracker, WaypointRegressionPullsEachWaypointToItsOwnObject) {
  const Scenario s = scenario();
  Rng rng(5);
  PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
  DecisionLog log(DecisionLog::Mode::Record);
  script(log);
  log.script(2, "identities", {101});
  OnlineTracker<double> tracker(model, s.grid, DecodeConfig{}, TrackingLossConfig{}, 0.5);
  for (size_t t = 0; t < 3; ++t) {
    TrackerFrame f = s.frames[t];
    f.labels = &s.labels[t];
    tracker.step(model.forward_with_features(s.voxels[t], true), f, &log);
  }
  ASSERT_EQ(tracker.tracks().size(), 1u);
  const auto& w = tracker.tracks().front().waypoints;
  ASSERT_GE(w.size(), 2u);
  EXPECT_EQ(w.back().identity, 101);
  EXPECT_EQ(w[w.size() - 2].identity, 100);
  const Pose2 to_ego = s.frames[2].to_world.inverse();
  double sum = 0;
  for (size_t k = w.size() - 2; k < w.size(); ++k) {  // the last T0 = 2 waypoints
    const BoxLabel* gt = nullptr;
    for (const BoxLabel& b : s.labels[size_t(w[k].frame)])
      if (b.instance == w[k].identity) gt = &b;
    ASSERT_NE(gt, nullptr);
    const auto world = s.frames[size_t(w[k].frame)].to_world.apply(gt->x, gt->y);
    const auto target = to_ego.apply(world[0], world[1]), at = to_ego.apply(w[k].box.x, w[k].box.y);
    for (int d = 0; d < 2; ++d) {
      const double e = std::abs(at[size_t(d)] - target[size_t(d)]);
      sum += e < 1 ? 0.5 * e * e : e - 0.5;  // smooth l1, beta 1
    }
  }
  double refine_reg = -1;
  for (const auto& [name, term] : tracker.losses())
    if (name == "refine_reg") refine_reg = term.item();
  EXPECT_NEAR(refine_reg, sum / 4, 1e-12);
}

namespace {

// Frames 1 and 2 of the scenario with a second detection on B's cell at frame 2, which the
// association leaves a newborn while B is continued by SOT: the header's output layer at zero
// (every box at its cell's centre with the prior size) and a single-cell SOT disc put the newborn
// and B's SOT step on the same cell. Returns the tracker after frame 2 and the log.
struct Continuity {
  std::vector<int64_t> ids;  // the tracks kept after frame 2
  std::vector<bool> last_from_sot;
  TrackerCounters counters;
  std::vector<int64_t> merge;  // the "merge_newborns" decision of frame 2 (empty when off)
  double score_a = 0;          // after frame 2 (with the merge off: whichever the NMS kept)
};

Continuity newborn_on_an_sot_track(bool merge, bool prefer_older) {
  Scenario s = scenario();
  s.tracker.max_speed_kmh = 1, s.tracker.merge_newborns = merge, s.tracker.nms_prefers_older = prefer_older;
  Rng rng(6);
  PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
  for (auto& [name, p] : model.named_parameters())
    if (name.rfind("header.output", 0) == 0) p->mutable_value().fill(0.0);
  DecisionLog log(DecisionLog::Mode::Record);
  log.script(0, "detections", {0, 2, 2, 0, 5, 5});
  log.script(0, "keep", {0, 1});
  log.script(1, "detections", {0, 2, 3, 0, 5, 5});
  log.script(1, "assignment", {0, 3});  // A's detection to A, the one on B's cell a newborn (column M + 1)
  OnlineTracker<double> tracker(model, s.grid, DecodeConfig{}, TrackingLossConfig{}, 0.5);
  Continuity c;
  for (size_t t = 0; t < 2; ++t) {
    TrackerFrame f = s.frames[t];
    f.labels = &s.labels[t];
    tracker.step(model.forward_with_features(s.voxels[t], true), f, &log);
  }
  for (const auto& track : tracker.tracks()) c.ids.push_back(track.id), c.last_from_sot.push_back(track.waypoints.back().from_sot);
  c.counters = tracker.counters();
  log.set_mode(DecisionLog::Mode::Replay);
  if (merge) c.merge = log.decide(1, "merge_newborns", [] { return std::vector<int64_t>{}; });
  return c;
}

}  // namespace

// Note [Track continuity]: the newborn on B's SOT cell becomes B's observation.
TEST(OnlineTracker, ANewbornOnAnSotTrackIsMergedIntoIt) {
  const Continuity off = newborn_on_an_sot_track(false, false);
  EXPECT_EQ(off.counters.births, 3);
  EXPECT_EQ(off.counters.births_beside_unmatched_track, 1);
  EXPECT_EQ(off.counters.ended_nms_by_younger + off.counters.ended_nms_by_older, 1);  // B and the newborn overlap: one goes
  const Continuity on = newborn_on_an_sot_track(true, false);
  EXPECT_EQ(on.merge, (std::vector<int64_t>{-1, 1}));  // detection 2 into the second continued track, B
  EXPECT_EQ(on.counters.births, 2);
  EXPECT_EQ(on.counters.newborns_merged, 1);
  EXPECT_EQ(on.ids, (std::vector<int64_t>{0, 1}));  // both kept, no newborn id taken
  EXPECT_EQ(on.last_from_sot, (std::vector<bool>{false, false}));
}

// Note [Track continuity]: without nms_prefers_older the newborn's score removes B in the track
// NMS; with it the older track B survives the overlap.
TEST(OnlineTracker, TheTrackNmsCanPreferTheOlderTrack) {
  const Continuity off = newborn_on_an_sot_track(false, false);
  EXPECT_EQ(off.counters.ended_nms_by_younger, 1);  // B, removed for the newborn
  EXPECT_EQ(off.counters.ended_nms_by_older, 0);
  EXPECT_EQ(std::find(off.ids.begin(), off.ids.end(), 1), off.ids.end());
  const Continuity c = newborn_on_an_sot_track(false, true);
  EXPECT_EQ(c.counters.ended_nms_by_older, 1);  // the newborn, removed for B
  EXPECT_EQ(c.counters.ended_nms_by_younger, 0);
  EXPECT_NE(std::find(c.ids.begin(), c.ids.end(), 1), c.ids.end());
  EXPECT_EQ(std::find(c.ids.begin(), c.ids.end(), 2), c.ids.end());
}

// The whole loop with a merge (frame 2's newborn taken as B's observation) is gradient-checked too.
TEST(OnlineTracker, WholeLoopGradientWithANewbornMerged) {
  Scenario s = scenario();
  s.tracker.merge_newborns = true, s.tracker.nms_prefers_older = true;
  Rng rng(7);
  PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
  DecisionLog log(DecisionLog::Mode::Record);
  script(log);
  log.script(1, "detections", {0, 2, 3, 0, 5, 5});
  log.script(1, "assignment", {0, 3});
  log.script(1, "merge_newborns", {-1, 1});
  const LoopRun first = run_loop(model, s, log);
  EXPECT_EQ(first.live_tracks, (std::vector<size_t>{2, 2, 2}));  // B observed at frame 2, on SOT at frame 3
  log.set_mode(DecisionLog::Mode::Replay);
  const GradcheckResult r = whole_loop_gradcheck("whole loop with a merge", model, s, log, iou_ranking());
  EXPECT_TRUE(r.ok) << r.message;
}

// tracking_loss.score_target "true_track": the score ranking pairs only a true track (within 2 m
// of its object) with a false one; with both of the scenario's tracks true there is no pair.
TEST(OnlineTracker, TheTrueTrackScoreTargetPairsTrueWithFalseTracks) {
  auto score_pairs = [](const Scenario& s, const std::string& target) {
    TrackingLossConfig loss;
    loss.score_target = target;
    FirstFrame first(s, loss, 1);
    return first.log.decide(0, "score_pairs", [] { return std::vector<int64_t>{}; });
  };
  Scenario s = scenario();
  EXPECT_FALSE(score_pairs(s, "iou").empty());
  EXPECT_TRUE(score_pairs(s, "true_track").empty());
  for (BoxLabel& b : s.labels[0])
    if (b.instance == 101) b.x += 6.0;  // B's detection now lies beyond identity_gate_m (5) of its object: a false track
  EXPECT_EQ(score_pairs(s, "true_track"), (std::vector<int64_t>{0, 1}));
  // "visible_track": B's object back on its track but without LiDAR points: B is false only there.
  Scenario hidden = scenario();
  for (BoxLabel& b : hidden.labels[0])
    if (b.instance == 101) b.has_points = false, b.num_lidar_pts = 0;
  EXPECT_TRUE(score_pairs(hidden, "true_track").empty());
  EXPECT_EQ(score_pairs(hidden, "visible_track"), (std::vector<int64_t>{0, 1}));
}

// Note [Forecast on velocity]: with tracking.forecast_detached_origin the forecast loss reaches no
// position: at the first frame MLP_refine enters the forecast only through the refined current
// position, so its gradient from L_predict is then 0 (and not without the switch).
TEST(OnlineTracker, ADetachedForecastOriginLeavesThePositionsAlone) {
  auto refine_gradient = [](bool detached) {
    Scenario s = scenario();
    s.tracker.forecast_detached_origin = detached;
    FirstFrame first(s, TrackingLossConfig{}, 8);
    for (const auto& [name, term] : first.tracker.losses())
      if (name == "predict") term.backward();
    double sum = 0;
    for (auto& [name, p] : first.model.named_parameters())
      if (name.rfind("tracking.refine", 0) == 0 && p->has_grad())
        for (int64_t i = 0; i < p->grad().numel(); ++i) sum += std::abs(p->grad().data()[i]);
    return sum;
  };
  EXPECT_GT(refine_gradient(false), 0.0);
  EXPECT_EQ(refine_gradient(true), 0.0);
}

// tracking.score_feature_detached: the score loss trains MLP_refine but reaches neither the
// LSTM nor MLP_merge before it (and without the switch it reaches the LSTM).
TEST(OnlineTracker, ADetachedScoreFeatureLeavesTheTrajectoryFeatureAlone) {
  auto gradient = [](bool detached, const std::string& group) {
    Scenario s = scenario();
    s.tracker.score_feature_detached = detached;
    TrackingLossConfig loss = iou_ranking();
    loss.score_loss = "bce";  // a term with a gradient at every track
    FirstFrame first(s, loss, 8);
    for (const auto& [name, term] : first.tracker.losses())
      if (name == "refine_score") {
        EXPECT_GT(term.item(), 0.0);
        term.backward();
      }
    double sum = 0;
    for (auto& [name, p] : first.model.named_parameters())
      if (name.rfind(group, 0) == 0 && p->has_grad())
        for (int64_t i = 0; i < p->grad().numel(); ++i) sum += std::abs(p->grad().data()[i]);
    return sum;
  };
  EXPECT_GT(gradient(false, "tracking.lstm"), 0.0);
  EXPECT_EQ(gradient(true, "tracking.lstm"), 0.0);
  EXPECT_EQ(gradient(true, "tracking.merge"), 0.0);  // the header still gets the residual logit's gradient
  EXPECT_GT(gradient(true, "tracking.refine"), 0.0);
}

// The loop's defaults, the "true_track" score target included (B's object moved 6 m off its SOT
// track at frame 2, beyond identity_gate_m, so that frame ranks a true track, A, above a false
// one, B); the forecast's origin and velocity stay on the tape as in the scenario, since finite
// differences would see what is detached on purpose.
TEST(OnlineTracker, WholeLoopGradientInDoubleWithTheDefaultSwitches) {
  Scenario s = scenario();
  for (BoxLabel& b : s.labels[1])
    if (b.instance == 101) b.x += 6.0;
  Rng rng(9);
  PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
  DecisionLog log(DecisionLog::Mode::Record);
  script(log);
  run_loop(model, s, log, {true, true, true}, {}, TrackingLossConfig{});
  log.set_mode(DecisionLog::Mode::Replay);
  EXPECT_EQ(log.decide(1, "score_pairs", [] { return std::vector<int64_t>{}; }), (std::vector<int64_t>{0, 1}));
  const GradcheckResult r = whole_loop_gradcheck("whole loop, the default switches", model, s, log, TrackingLossConfig{});
  EXPECT_TRUE(r.ok) << r.message;
}

// tracking_loss.score_loss "bce": the refined score's term is each track's binary cross-entropy
// against its label, the mean over the frame's tracks: with both of the scenario's tracks true
// (frame 1, no pair to rank, so "margin" gives 0) it is the mean of -log(score); and the whole
// loop with it (B moved off its object at frame 2, a false track) is gradient-checked.
TEST(OnlineTracker, TheBceScoreLossIsEachTracksCrossEntropy) {
  const Scenario s = scenario();
  auto first_frame = [&](const std::string& score_loss, double& expected) {
    TrackingLossConfig loss;
    loss.score_loss = score_loss;
    FirstFrame first(s, loss, 11);
    const std::vector<OnlineTrack<double>>& tracks = first.tracker.tracks();
    EXPECT_EQ(tracks.size(), 2u);
    expected = 0;
    for (const OnlineTrack<double>& t : tracks) expected -= std::log(t.score) / double(tracks.size());
    for (const auto& [name, term] : first.tracker.losses())
      if (name == "refine_score") return term.item();
    return -1.0;
  };
  double expected = 0;
  EXPECT_EQ(first_frame("margin", expected), 0.0) << "both tracks true: no pair to rank";
  const double bce = first_frame("bce", expected);
  EXPECT_GT(bce, 0.0);
  EXPECT_NEAR(bce, expected, 1e-9);

  Scenario moved = scenario();
  for (BoxLabel& b : moved.labels[1])
    if (b.instance == 101) b.x += 6.0;
  TrackingLossConfig loss;
  loss.score_loss = "bce";
  Rng rng(12);
  PnPNet<double> model(moved.backbone, moved.header, moved.tracker, rng);
  DecisionLog log(DecisionLog::Mode::Record);
  script(log);
  run_loop(model, moved, log, {true, true, true}, {}, loss);
  log.set_mode(DecisionLog::Mode::Replay);
  const std::vector<int64_t> labels = log.decide(1, "score_labels", [] { return std::vector<int64_t>{}; });
  EXPECT_EQ(labels, (std::vector<int64_t>{std::bit_cast<int64_t>(1.0), std::bit_cast<int64_t>(0.0)}))
      << "frame 2 has a true and a false track";
  const GradcheckResult r = whole_loop_gradcheck("whole loop, the bce score loss", model, moved, log, loss);
  EXPECT_TRUE(r.ok) << r.message;
}

// tracking_loss.false_detections (issue 25's hypothesis 6): both objects moved 6 m off at frame 2,
// beyond identity_gate_m (5), so both of that frame's detections stand for no object. "ignore"
// gives the frame no affinity term; "newborn" gives each a term whose positive is its newborn column
// (no track may take it), so the summed affinity grows, and the whole loop with those terms is
// gradient-checked.
TEST(OnlineTracker, AFalseDetectionsAffinityTermPrefersItsNewbornColumn) {
  Scenario s = scenario();
  for (BoxLabel& b : s.labels[1]) b.x += 6.0;
  auto affinity = [&](const std::string& mode, GradcheckResult* check) {
    Rng rng(10);
    PnPNet<double> model(s.backbone, s.header, s.tracker, rng);
    DecisionLog log(DecisionLog::Mode::Record);
    script(log);
    TrackingLossConfig loss = iou_ranking();
    loss.false_detections = mode;
    const LoopRun run = run_loop(model, s, log, {true, true, true}, {}, loss);
    if (check) {
      log.set_mode(DecisionLog::Mode::Replay);
      *check = whole_loop_gradcheck("whole loop, a false detection's affinity term", model, s, log, loss);
    }
    return run.term_sums.at("affinity");
  };
  GradcheckResult r;
  const double ignored = affinity("ignore", nullptr), newborn = affinity("newborn", &r);
  EXPECT_GT(newborn, ignored);
  EXPECT_TRUE(r.ok) << r.message;
}
