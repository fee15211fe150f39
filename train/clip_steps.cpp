// The training losses of a clip, per model kind; see clip_steps.h.
#include "train/clip_steps.h"

#include "autograd/error.h"
#include "autograd/ops/elementwise.h"
#include "autograd/tape.h"
#include "train/detection_targets.h"
#include "train/forecast_targets.h"

namespace pnp {

namespace {

double weight_of(const TrackingLossConfig& w, const std::string& name) {
  if (name == "affinity") return w.affinity;
  if (name == "sot") return w.sot;
  if (name == "refine_score") return w.refine_score;
  if (name == "refine_reg") return w.refine_reg;
  if (name == "predict") return w.predict;
  throw Error("tracking_loss: no weight for the term '" + name + "'");
}

// The clip's loss: the frames' summed loss over their count, logged first, then each term's mean.
ClipLoss mean_over_frames(const Var<float>& total, double frames, const NamedSums& terms) {
  ClipLoss out;
  out.total = total / frames;
  out.terms = {{"loss", double(out.total.item())}};
  for (const auto& term : terms.means()) out.terms.push_back(term);
  return out;
}

}  // namespace

void NamedSums::add(const std::string& name, double value) {
  for (auto& [n, sum] : sums_)
    if (n == name) {
      sum += value;
      return;
    }
  sums_.emplace_back(name, value);
}

std::vector<std::pair<std::string, double>> NamedSums::means() const {
  std::vector<std::pair<std::string, double>> out;
  for (const auto& [name, sum] : sums_) out.emplace_back(name, sum / double(steps_));
  return out;
}

double ClipLoss::term(const std::string& name) const {
  for (const auto& [n, v] : terms)
    if (n == name) return v;
  throw Error("ClipLoss: no term '" + name + "'");
}

ClipLoss detection_clip_loss(Detector<float>& model, const Clip& clip, const RunConfig& rc) {
  const DetectionGrid grid = rc.detection_grid();
  Var<float> total;  // [] the clip's weighted loss
  NamedSums frames;
  for (const ClipFrame& frame : clip.frames) {
    const DetectionTargets targets = make_detection_targets(frame.labels, grid, int64_t(rc.model.classes.size()), rc.targets);
    const DetectionLoss<float> loss = detection_loss(model.forward(frame.voxels), targets, rc.loss);
    total = total.defined() ? total + loss.total : loss.total;
    for (const auto& [name, value] : loss.log_terms()) frames.add(name, value);
    frames.end_step();
  }
  return mean_over_frames(total, double(clip.frames.size()), frames);
}

bool backbone_on_tape(int64_t t, int64_t frames, int64_t tape_frames) { return tape_frames < 0 || t >= frames - tape_frames; }

TrackerFrame tracker_frame(const Clip& clip, int32_t t) {
  const ClipFrame& f = clip.frames[size_t(t)];
  TrackerFrame info;
  info.timestamp_us = f.frame.timestamp;
  info.dt_s = t == 0 ? 0.0 : f.dt_s;
  info.to_world = Pose2::from_rigid(clip.transform(t, 0));
  info.ego_vx = f.ego_vx, info.ego_vy = f.ego_vy, info.ego_yaw_rate = f.ego_yaw_rate;
  info.labels = &f.labels;
  return info;
}

TrackerFrame online_tracker_frame(const ClipFrame& f, bool first) {
  TrackerFrame info;
  info.timestamp_us = f.frame.timestamp;
  info.dt_s = first ? 0.0 : f.dt_s;
  info.to_world = Pose2::from_rigid(f.ego_to_global);
  info.ego_vx = f.ego_vx, info.ego_vy = f.ego_vy, info.ego_yaw_rate = f.ego_yaw_rate;
  return info;
}

ClipLoss pnpnet_clip_loss(PnPNet<float>& model, const Clip& clip, const RunConfig& rc) {
  const DetectionGrid grid = rc.detection_grid();
  const TrackingLossConfig& w = rc.tracking_loss;
  OnlineTracker<float> tracker(model, grid, rc.decode, w, rc.predict.step_s);
  const int64_t L = int64_t(clip.frames.size()), memory = rc.train.memory_frames;
  PNP_CHECK(memory < L, "pnpnet_clip_loss: a clip of ", L, " frames has no frame after its ", memory, " memory frames");
  Var<float> total;  // [] the clip's weighted loss
  NamedSums frames;
  for (int32_t t = 0; t < int32_t(L); ++t) {
    const ClipFrame& frame = clip.frames[size_t(t)];
    const bool with_loss = t >= memory;
    std::unique_ptr<NoGradGuard> no_grad;
    if (!with_loss) no_grad = std::make_unique<NoGradGuard>();
    // Past the tape_frames most recent ones, the backbone pass leaves the tape; the header still trains on the frame.
    const DetectorOutput<float> out =
        model.forward_with_features(frame.voxels, backbone_on_tape(t - memory, L - memory, rc.train.tape_frames));
    TrackerFrame info = tracker_frame(clip, t);
    info.with_losses = with_loss;
    tracker.step(out, info);
    if (!with_loss) continue;
    const DetectionTargets targets = make_detection_targets(frame.labels, grid, int64_t(rc.model.classes.size()), rc.targets);
    const DetectionLoss<float> detect = detection_loss(out.header, targets, rc.loss);
    Var<float> frame_total = detect.total * w.detect;
    frames.add("detect", double(detect.total.item()));
    for (const auto& [name, value] : detect.log_terms()) frames.add(name, value);
    for (const auto& [name, term] : tracker.losses()) {
      frame_total = frame_total + term * weight_of(w, name);
      frames.add(name, double(term.item()));
    }
    frames.add("tracks", double(tracker.tracks().size()));
    frames.end_step();
    total = total.defined() ? total + frame_total : frame_total;
  }
  return mean_over_frames(total, double(L - memory), frames);
}

ClipLoss wo_track_clip_loss(WoTrackNet<float>& model, const Clip& clip, const RunConfig& rc) {
  const DetectionGrid grid = rc.detection_grid();
  const TrackingLossConfig& w = rc.tracking_loss;
  const int64_t L = int64_t(clip.frames.size()), memory = rc.train.memory_frames;
  PNP_CHECK(memory < L, "wo_track_clip_loss: a clip of ", L, " frames has no frame after its ", memory, " memory frames");
  Var<float> total;  // [] the clip's weighted loss
  NamedSums frames;
  for (int32_t t = int32_t(memory); t < int32_t(L); ++t) {  // no memories to fill: the frames with losses alone
    const ClipFrame& frame = clip.frames[size_t(t)];
    const WoTrackOutput<float> out = model.forward_with_forecast(frame.voxels);
    const DetectionTargets targets = make_detection_targets(frame.labels, grid, int64_t(rc.model.classes.size()), rc.targets);
    const DetectionLoss<float> detect = detection_loss(out.header, targets, rc.loss);
    const Var<float> predict = forecast_loss(out.forecast, make_forecast_targets(targets, frame.labels, model.waypoints()));
    frames.add("detect", double(detect.total.item()));
    for (const auto& [name, value] : detect.log_terms()) frames.add(name, value);
    frames.add("predict", double(predict.item()));
    frames.end_step();
    const Var<float> frame_total = detect.total * w.detect + predict * w.predict;
    total = total.defined() ? total + frame_total : frame_total;
  }
  return mean_over_frames(total, double(L - memory), frames);
}

}  // namespace pnp
