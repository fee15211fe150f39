// One clip through a model, for training: the loss on the tape and its terms for the log, one
// function per model kind (the trainer picks it; train/trainer.h).
//   * detection_clip_loss: the detector on every frame, the mean of the frames' detection losses;
//   * pnpnet_clip_loss: the whole online loop (pnpnet/online_tracker.h) over the clip's frames in
//     order, with no teacher forcing: tracking and forecasting consume only the model's own
//     detections and tracks; the labels enter only the losses and the identities. The first
//     train.memory_frames frames run without gradient and their losses are dropped (they fill
//     the feature and track memories, so the LSTM sees long tracks in a short clip; the identities
//     are still matched there); of the frames with losses only the last train.tape_frames keep
//     their backbone pass on the tape (-1: all; the header trains on every one). The loss is the mean
//     over the frames with losses of sum_k w_k L_k (tracking_loss: detect, affinity, sot,
//     refine_score, refine_reg, predict).
//   * wo_track_clip_loss: the w/o-track baseline on the same clips: the frames with losses alone
//     (after train.memory_frames; nothing to remember without tracks), each with its detection
//     loss and the forecast header's (train/forecast_targets.h), weighted by tracking_loss.detect
//     and .predict; the mean over those frames.
// Positions live in the clip's first frame (Clip::transform: ego motion and augmentation).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "data/clips.h"
#include "pnpnet/pnpnet.h"
#include "pnpnet/wo_track.h"
#include "train/config.h"

namespace pnp {

// Named values summed over steps or frames, in first-seen order; means() divides by the count of
// end_step() calls. The one accumulator of logged terms (trainer and clip losses).
class NamedSums {
 public:
  void add(const std::string& name, double value);
  void end_step() { ++steps_; }
  int64_t steps() const { return steps_; }
  std::vector<std::pair<std::string, double>> means() const;
  void reset() { sums_.clear(), steps_ = 0; }

 private:
  std::vector<std::pair<std::string, double>> sums_;
  int64_t steps_ = 0;
};

struct ClipLoss {
  Var<float> total;                                   // scalar, on the tape
  std::vector<std::pair<std::string, double>> terms;  // "loss" first, then every term as it is logged
  double term(const std::string& name) const;         // throws naming a missing term
};

ClipLoss detection_clip_loss(Detector<float>& model, const Clip& clip, const RunConfig& rc);
ClipLoss pnpnet_clip_loss(PnPNet<float>& model, const Clip& clip, const RunConfig& rc);
ClipLoss wo_track_clip_loss(WoTrackNet<float>& model, const Clip& clip, const RunConfig& rc);

// Whether frame t of the `frames` frames with losses keeps its backbone pass on the tape
// (train.tape_frames: the most recent ones; memory frames never do).
bool backbone_on_tape(int64_t t, int64_t frames, int64_t tape_frames);

// The tracker's view of a clip frame: time step, pose into the clip's first frame, ego motion, labels.
TrackerFrame tracker_frame(const Clip& clip, int32_t t);
// Online (pnp_track, pnp_eval): a scene's frame with its global pose; `first` at the scene's first frame. No labels.
TrackerFrame online_tracker_frame(const ClipFrame& frame, bool first);

}  // namespace pnp
