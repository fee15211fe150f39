// The whole online loop of PnPNet, gradient-checked in double (Note [Recorded decisions]): a tiny
// model (8 x 8 output grid, widths of 4, T = 3, T0 = 2) over 3 frames scripted to hold a birth
// (frame 1: two newborns), a match (frames 2 and 3), a single-object-tracking step (frame 2) and a
// death (frame 3: a second SOT frame past max_sot_frames = 1). The loss is the sum of every
// term: detection, affinity, SOT, score ranking, waypoint regression, forecasting. The tiny grid
// has fewer cells than min_negatives, so the detection loss uses every negative (no mining to
// record). Also: the frame-3 affinity loss reaches frame 1's backbone pass through the memories,
// and with only the last backbone pass on the tape (train.tape_frames = 1) the header and the
// tracking heads still get the whole loop's gradient. A fresh model forecasts constant velocity.
// And the losses' rules: an SOT step has no positive for an object outside its disc, and waypoint
// regression pulls each waypoint to the object it stood for at its own frame.
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "autograd/autograd.h"
#include "autograd/gradcheck.h"
#include "common/loop_scenario.h"
#include "pnpnet/online_tracker.h"
#include "train/detection_targets.h"

using namespace pnp;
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
                 const std::vector<Var<double>>& feature_shift = {}) {
  OnlineTracker<double> tracker(model, s.grid, DecodeConfig{}, TrackingLossConfig{}, 0.5);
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

// The scenario's decisions: scripted, the rest recorded on a first pass; ready to replay.
DecisionLog recorded(PnPNet<double>& model, const Scenario& s) {
  DecisionLog log(DecisionLog::Mode::Record);
  script(log);
  run_loop(model, s, log);
  log.set_mode(DecisionLog::Mode::Replay);
  return log;
}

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
