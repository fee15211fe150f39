// PnPNet's online loop (Section 3, ../shared/docs/pnpnet-spec.md items 4-9): one call per frame
// takes the detector's output (F_bev and the header) and returns the tracks with forecasts.
//
//   memories    F_bev of this frame and the `feature_memory` before it, with their poses, ego motion and (in
//               training) ground truth; per track its last T + 1 waypoints (positions that carry
//               gradient, in the tracker's world frame), score, id, length and identity.
//   detections  the header decoded (threshold, top-K, NMS, N per class); a detection's position
//               is the cell centre plus the header's offset there, on the tape.
//   association C[i, j] = MLP_pair(f(D_i), h(P_j), D_i - o_j) within a class, o_j the track's
//               last position or its prediction (Note [Pair displacement]),
//               C[i, M + i] = MLP_unary(f(D_i)); exact assignment, maximising.
//   SOT         each unmatched track: the cells within max speed x dt of its last position, the
//               best by MLP_pair(f(cell), h(P_j), cell - o_j) continues it (the cell centre plus
//               the header's offset; size and heading from the track).
//   refinement  h over the updated tracks -> new score and offsets of the last T0 waypoints
//               (frame t's axes), applied; the new score logit is MLP_refine's (with
//               tracking.residual_score, plus the header's at the track's observation, off the tape at SOT cells with
//               tracking.sot_score_detached); rotated NMS on the new scores, top M per class; a
//               track also ends after more than max_sot_frames consecutive SOT frames.
//   forecast    MLP_predict(h) -> the next W positions relative to the current one moved on at the
//               track's velocity (Note [Forecast on velocity]), frame t.
//
// Note [Positions on the tape]
//   * every position is a function of the weights: the detection's and the SOT cell's offsets
//     come from the header, refinement adds its offsets; the features of a waypoint are re-read
//     at its refined position, so the gradient reaches the header and the refinement through
//     the bilinear sampling, and the object velocity (finite differences of positions) carries
//     gradient too. The whole-loop gradient check covers it.
//   * the object feature of a fresh observation (a detection, an SOT candidate) has object
//     velocity 0 (the spec's newborn); the pair score sees the displacement instead.
//   * a detection with no ground truth within the identity gate takes part in no affinity term
//     (with tracking_loss.false_detections "newborn": its positive is its newborn column);
//     a track carries the identity of its latest matched detection (none when that one had none).
//   * each waypoint keeps the identity of its own observation (an SOT waypoint the track's at that
//     frame): refine_reg pulls a waypoint to the object it stood for at its frame, so a switch does
//     not teach moving the track's past onto the new object's;
//   * the SOT loss has a positive only when a candidate cell lies on the object (its centre within
//     half a cell's diagonal of the object's): an object outside the searched disc teaches nothing.
//   * with tracking.gate_pairs, a detection whose identity's track lies beyond the gate has no
//     pair with that track (it could not be matched to it online either): its positive is then
//     the newborn column (decision).
// Note [Pair displacement]
//   BEV features are translation-invariant, so MLP_pair also sees where the observation lies
//   relative to the track (spec item 6's decision). With tracking.pair_displacement "last"
//   (default) that is the displacement from the track's last position; with "predicted" it is
//   measured from the track's constant-velocity prediction: its last position moved on for this
//   frame's time step at the velocity of Note [Forecast on velocity], fitted over
//   tracking.forecast_velocity_frames positions (over 2, the last step's motion, when that is 0;
//   a newborn's prediction is its last position). Both carry gradient into the positions. The
//   pair gate and the SOT candidates stay around the last position (the maximum-speed bound).
// Note [Forecast on velocity]
//   With tracking.forecast_velocity_frames n > 0 a track's forecast s steps ahead is its current
//   position + v (s steps) + MLP_predict's waypoint s, v the least-squares slope of its last n
//   (refined) positions against their timestamps (0 for a newborn). v is detached and computed
//   off the tape: L_predict reaches the current position (as in the paper's form) and MLP_predict
//   (and through h everything before it), not the past positions through the fit (decision,
//   measured: with v on the tape the forecast loss pulled the refined boxes off their objects, AP
//   at 0.5 m from the detector's ~77 to 37). With the output layer starting at zero
//   (tracking.heads.zero_init_outputs) a fresh model forecasts constant velocity and MLP_predict
//   learns what constant velocity gets wrong (decision, measured: the paper's MLP_predict starts
//   from "stays put", and at the config's 300 steps of then that stayed behind the KF's
//   constant-velocity forecasts). n = 0 gives the paper's form, MLP_predict alone.
//   With tracking.forecast_detached_origin the current position enters the forecast off the tape
//   too: L_predict then reaches MLP_predict and h only, and no position (issue 25, hypothesis 2:
//   the forecast's errors of metres pull the boxes harder than refine_reg holds them).
// Note [Track continuity]
//   Measured on a trained model (pnp_eval's tracker_counters and tracking_breakdown, issue 25): of
//   the identity switches the devkit counts, most are an object's track ending and another
//   starting, and the loop's own counts show where: the track NMS removing a track for a younger
//   overlapping one (a newborn on the detection the association did not give the track), and
//   newborns started beside a track left unmatched. Two switches, both on by default (decision,
//   measured: README, "What costs PnPNet AMOTA against the KF"):
//   * tracking.merge_newborns: after the association and SOT, a newborn whose box overlaps (BEV
//     IoU above nms_iou) a track continued by SOT at this frame is that track's observation (its
//     SOT waypoint replaced by the detection's, on the tape as a match's): in detection order,
//     each newborn takes the not yet merged track it overlaps most (a decision of the log:
//     "merge_newborns");
//   * tracking.nms_prefers_older: the track NMS ranks every track born before this frame above
//     every newborn (the reported score is unchanged), so a newborn never removes an older track.
//   A third, a survivor of the NMS taking the id of an older track it removed, was measured
//   too (a switch not kept) and lost: more false positives and swaps.
// Note [SOT switches]
//   Issue 25's hypothesis 4: single-object tracking searches around the last position (no
//   motion), always continues, may land on an object a matched detection holds, and a track is
//   re-matched within the speed bound (3.9 m at 10 Hz) where the KF gates at 2 m around its
//   prediction. Four switches, each off by default, evaluation- and training-time alike (their
//   choices are part of the recorded "pairs", "sot_candidates" and "sot" decisions):
//   * tracking.sot_search "predicted": the SOT disc is centred on the track's constant-velocity
//     prediction (Note [Pair displacement]'s fit over forecast_velocity_frames positions), not on
//     its last position; the radius stays max speed x dt;
//   * tracking.sot_avoids_matches: no candidate cell whose centre lies inside the box of a
//     detection of the track's class matched to another track at this frame (a track with no
//     candidate left ends, counted as ended_no_candidate);
//   * tracking.sot_min_score s > 0: when the best candidate's header score (the sigmoid of the
//     class logit at that cell) is below s the track is lost and ends (ended_sot_lost);
//   * tracking.gate_m g > 0: a detection pairs with a track within g of its last position, in
//     place of the speed bound (with gate_pairs).
//   A fifth, on the score (hypothesis 7), is tracking.sot_score_detached (pnpnet.h). Measured:
//   README, "What costs PnPNet AMOTA against the KF".
// Note [Ablation switches]
//   The paper's Table 4 removes one module at a time; each tracking.* switch below removes only
//   its own (tests/train/test_ablations.cpp), and a removed module's loss term is logged as 0:
//   * motion_feature false: MLP_merge reads the sampled BEV feature alone (no object or ego velocity);
//   * single_object_tracking false: an unmatched track is not continued at that frame: it is not
//     reported, keeps its history and takes part in the next frames' association (its pair gate
//     and "predicted" origin over the time since its last position, its object velocity over the
//     real time between waypoints) until it is matched, or ends after more than max_sot_frames
//     frames without a match or when its last waypoint leaves the feature memory;
//   * rescore false: a track's score is the header's at its observation (the detection's, or the
//     SOT cell's), which ranks the NMS and is reported; no refine_score loss;
//   * refine_offsets false: MLP_refine's offsets are not applied; no refine_reg loss.
// Losses (training, with the frame's labels), unweighted, in frame t's ego coordinates:
//   affinity, sot, refine_score (max-margin, margin `margin`), refine_reg, predict (smooth l1).
// Discrete choices go through a DecisionLog (Note [Recorded decisions], pnpnet.h).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "autograd/tape.h"
#include "data/frames.h"
#include "pnpnet/detection.h"
#include "pnpnet/pnpnet.h"

namespace pnp {

struct TrackingLossConfig {  // config section "tracking_loss": the margins and every term's weight
  double margin = 0.2;       // [0.2] affinity, SOT and score ranking
  double detect = 1, affinity = 1, sot = 1, refine_score = 1, refine_reg = 1, predict = 1;
  // What the score ranking ranks by: "iou" (the spec's: ordered pairs of tracks by their boxes'
  // IoU with their objects) or "true_track" (issue 25's, the default: decision, measured; every pair of a true track, within
  // tracking.identity_gate_m (2 m, the devkit's match distance) of its object, and a false one, i.e. one with no object or off it; an
  // object without LiDAR points counts, so tracks carried through occlusion by SOT keep their rank and survive the top M: measured,
  // requiring points cut them there and made identity switches).
  // "visible_track": a true track's object must have LiDAR points, as the devkit's ground truth
  // does (measured from scratch on three seeds and left off: IDS behind, AMOTA no better; README).
  std::string score_target = "true_track";
  // How the refined score learns score_target: "margin" (the paper's: the max-margin loss over
  // ordered pairs of one frame's tracks, which orders tracks within a frame only) or "bce" (issue
  // 25's: each track's refined logit against its label, 1 or 0, or its IoU with "iou", by binary
  // cross-entropy, the mean over the frame's tracks; a score the devkit can threshold across frames
  // and scenes, as a detector's classification is trained).
  std::string score_loss = "margin";
  // The affinity term of a detection with no ground truth within tracking.identity_gate_m: "ignore"
  // (none: the spec leaves it open) or "newborn" (issue 25's hypothesis 6: its positive is its
  // newborn column, so matching a false detection to any track is a negative, as learned nuScenes
  // associators treat false detections; measured from scratch on three seeds and left off: AMOTA
  // behind on every seed; README).
  std::string false_detections = "ignore";
  void validate() const;
};

// What the loop needs to know of a frame besides the detector's output.
struct TrackerFrame {
  int64_t timestamp_us = 0;
  double dt_s = 0;  // since the previous frame, from timestamps (0 at the first)
  Pose2 to_world;   // this frame's ego plane -> the tracker's world frame
  double ego_vx = 0, ego_vy = 0, ego_yaw_rate = 0;
  const std::vector<BoxLabel>* labels = nullptr;  // training: the frame's ground truth (ego coordinates); nullptr online
  bool with_losses = true;                        // with labels: compute the losses (false: identities only, a memory frame of a clip)
};

// A track at a frame, as the loop reports it (values).
struct TrackReport {
  int64_t id = 0;
  int32_t class_index = 0;
  BevBox box_ego, box_world;
  double score = 0;               // the track's (re-)score, sigmoid of its new logit
  double detection_score = 0;     // the header's score at this frame's observation (the detection's, or the SOT cell's)
  int64_t length = 0;             // frames since birth
  bool from_sot = false;          // continued by single-object tracking at this frame
  double vx_ego = 0, vy_ego = 0;  // finite difference of its last two positions over their time apart, m/s (0 for a newborn)
  std::vector<std::array<double, 2>> forecast_ego, forecast_world;  // [W] x, y
};

template <class T>
struct Waypoint {
  int64_t frame = 0;         // the loop's frame counter
  int64_t timestamp_us = 0;  // the frame's, microseconds
  Var<T> position;           // [1, 2] world x, y
  Var<T> logit;              // [1] the header's score logit at the observation's cell (the base of the track's score)
  BevBox box;                // world; x, y are the position's value
  bool from_sot = false;
  Row identity = kNone;  // training: the object this observation stood for (the track's identity at this frame)
};

template <class T>
struct OnlineTrack {
  int64_t id = 0;
  int32_t class_index = 0;
  std::vector<Waypoint<T>> waypoints;  // the last T + 1, oldest first
  int64_t length = 0, sot_run = 0;
  Row identity = kNone;
  double score = 0;
};

template <class T>
struct MemoryFrame {
  int64_t frame = 0;
  Var<T> map;  // [1, H, W, C]: F_bev, channels-last
  TrackerFrame info;
  std::vector<BoxLabel> labels;  // the frame's ground truth of configured classes within range
};

// What the loop decided, counted over the frames since reset() (pnp_eval sums them over a split):
// why tracks end and where newborns start, the tracker-side half of Note [Tracking error causes].
struct TrackerCounters {
  int64_t frames = 0, births = 0, matches = 0, sot_steps = 0;
  int64_t births_beside_unmatched_track = 0;  // a newborn within identity_gate_m of a track of its class left unmatched this frame
  int64_t newborns_merged = 0;                // taken as an SOT-continued track's observation (tracking.merge_newborns)
  int64_t ended_sot_limit = 0;                // more than max_sot_frames consecutive SOT frames
  int64_t ended_sot_lost = 0;                 // its best SOT cell's header score below tracking.sot_min_score
  int64_t ended_no_candidate = 0;             // no SOT cell left (off the grid, or tracking.sot_avoids_matches)
  int64_t ended_nms_by_younger = 0;           // removed by the NMS for a younger track overlapping it
  int64_t ended_nms_by_older = 0;             // removed by the NMS for an older (or as old) track overlapping it
  int64_t ended_top_m = 0;                    // past the top M of its class without an overlap
  void add(const TrackerCounters& o);
  std::vector<std::pair<std::string, int64_t>> items() const;  // name, count
};

template <class T>
class OnlineTracker {
 public:
  OnlineTracker(PnPNet<T>& model, const DetectionGrid& grid, const DecodeConfig& decode, const TrackingLossConfig& loss,
                double forecast_step_s);
  void reset();  // a new scene
  // One frame. With frame.labels (and with_losses) the frame's loss terms are computed too (losses()).
  std::vector<TrackReport> step(const DetectorOutput<T>& out, const TrackerFrame& frame, DecisionLog* log = nullptr);
  // The last step's unweighted terms: affinity, sot, refine_score, refine_reg, predict (scalars; 0 without pairs).
  const std::vector<std::pair<std::string, Var<T>>>& losses() const { return losses_; }
  const std::vector<OnlineTrack<T>>& tracks() const { return tracks_; }
  // Without single-object tracking: the tracks unmatched at the last frame, waiting for a match (not reported).
  const std::vector<OnlineTrack<T>>& waiting() const { return held_; }
  int64_t frame() const { return frame_; }
  const TrackerCounters& counters() const { return counters_; }

 private:
  struct Association {
    std::vector<int64_t> det_to_track;          // [N] track index, -1 = newborn
    std::vector<int64_t> track_matched;         // [M] detection index, -1 = unmatched
    std::vector<std::array<int64_t, 2>> pairs;  // [P] (detection, track) of the same class
    Var<T> scores;                              // [P + N] pair affinities, then the newborn column
    std::vector<Var<T>> sot_continued;          // [M] the SOT position [1, 2] ego, undefined when none
    std::vector<Var<T>> sot_logit;              // [M] the header's logit [1] at the SOT cell
    std::vector<uint8_t> sot_lost;              // [M] SOT gave the track up (tracking.sot_min_score)
  };
  Var<T> cell_positions(const Var<T>& header, const std::vector<Detection>& cells) const;  // [K, 2] ego
  Var<T> cell_logits(const Var<T>& header, const std::vector<Detection>& cells) const;     // [K] the class's score logit
  int64_t logit_index(const Detection& cell) const;  // where the cell's class logit lies in the flat header [7 C H W]
  Var<T> observation_features(const Var<T>& map, const Var<T>& ego_xy, const TrackerFrame& info) const;
  Var<T> trajectory_features(const std::vector<OnlineTrack<T>>& tracks) const;                        // [M, H]
  Var<T> last_positions(const std::vector<OnlineTrack<T>>& tracks, const Pose2& world_to_ego) const;  // [M, 2]
  Var<T> pair_origins(const std::vector<OnlineTrack<T>>& tracks, const Pose2& world_to_ego) const;    // [M, 2] Note [Pair displacement]
  Var<T> predicted_positions(const std::vector<OnlineTrack<T>>& tracks, const Pose2& world_to_ego) const;  // [M, 2] moved on for this step
  double seconds_since_last(const OnlineTrack<T>& track) const;  // from its last waypoint to this frame (the frame's dt when continued)
  // [M, 2] world axes, m/s: the least-squares velocity of each track's last `frames` positions (Note [Forecast on velocity]).
  Var<T> velocities(const std::vector<OnlineTrack<T>>& tracks, int64_t frames) const;
  std::vector<Detection> detections(const Var<T>& header, DecisionLog& log) const;
  std::vector<Row> identities(const std::vector<Detection>& detections, DecisionLog& log) const;
  Association associate(const std::vector<Detection>& dets, const Var<T>& det_xy, const Var<T>& f_det, const Var<T>& h,
                        const Var<T>& last_xy, const Var<T>& origin_xy, DecisionLog& log);
  Var<T> affinity_loss(const std::vector<Detection>& dets, const std::vector<Row>& ids, const Association& a, DecisionLog& log) const;
  void single_object_tracking(const Var<T>& header, const Var<T>& h, const std::vector<Detection>& dets, const Var<T>& last_xy,
                              const Var<T>& origin_xy, Association& a, DecisionLog& log);
  // The SOT decision "sot_candidates": for each unmatched track its cells within max speed x dt of
  // its centre [M, 2] (Note [SOT switches]), flat: a count, then (row, column) pairs.
  std::vector<int64_t> sot_candidate_cells(const std::vector<int64_t>& unmatched, const Var<T>& centre, const std::vector<Detection>& dets,
                                           const Association& a) const;
  // tracking.sot_avoids_matches: whether the cell (row, column)'s centre lies inside the box of a
  // detection of this class matched to a track at this frame.
  bool held_by_a_match(const std::vector<Detection>& dets, const Association& a, int32_t class_index,
                       std::pair<int64_t, int64_t> cell) const;
  Var<T> sot_loss(const std::vector<int64_t>& unmatched, const std::vector<std::vector<int64_t>>& candidates,
                  const std::vector<Detection>& cells, const Var<T>& scores, DecisionLog& log) const;
  void update_tracks(const std::vector<Detection>& dets, const Var<T>& det_xy, const Var<T>& det_logit, const std::vector<Row>& ids,
                     const Association& a, DecisionLog& log);
  // tracking.merge_newborns: [N] for each unmatched detection the index into `continued` of the
  // SOT-continued track it overlaps most (BEV IoU above nms_iou), or -1.
  std::vector<int64_t> newborn_merges(const std::vector<Detection>& dets, const Association& a,
                                      const std::vector<OnlineTrack<T>>& continued, DecisionLog& log) const;
  std::vector<TrackReport> refine_and_forecast(DecisionLog& log);
  Var<T> apply_refinement(const Refinement<T>& refinement);        // moves the last T0 waypoints, sets the scores; -> [M] logits
  double nms_rank(const OnlineTrack<T>& track) const;              // what the track NMS sorts by (tracking.nms_prefers_older)
  std::vector<int64_t> keep_tracks(DecisionLog& log) const;        // the NMS and top-M survivors, by index
  void count_removed(const std::vector<int64_t>& kept);            // counters_: why the tracks the NMS and top M removed ended
  std::vector<TrackReport> reports(const Var<T>& forecast) const;  // forecast [K, W, 2] of the kept tracks
  std::vector<double> score_labels() const;                        // [M] each track's score_target label this frame
  void refinement_losses(const Var<T>& score, DecisionLog& log);   // score [M] the tracks' new logits
  Var<T> predict_loss(const Var<T>& forecast) const;               // forecast [K, W, 2] of the kept tracks
  Var<T> hinge(const Var<T>& scores, const std::vector<std::array<int64_t, 2>>& pairs, const std::string& name, DecisionLog& log) const;
  const BoxLabel* truth(int64_t frame, Row instance) const;  // a memory frame's label of an instance, nullptr if absent

  PnPNet<T>& model_;
  TrackerConfig config_;
  DetectionGrid grid_;
  DecodeConfig decode_;
  TrackingLossConfig loss_;
  double forecast_step_s_;
  int64_t classes_ = 1;
  std::vector<MemoryFrame<T>> memory_;
  std::vector<OnlineTrack<T>> tracks_;
  std::vector<OnlineTrack<T>> held_;  // without SOT: tracks unmatched at this frame, waiting for a match (Note [Ablation switches])
  int64_t frame_ = -1, next_id_ = 0;
  bool training_ = false;  // the frame has labels: losses are computed
  std::vector<std::pair<std::string, Var<T>>> losses_;
  TrackerCounters counters_;
};

// The online entry point: a frame's occupied voxels and its pose in, the tracks with their
// forecasts out, no gradient (pnp_track, pnp_eval). Frames of one scene in order; reset() between scenes.
template <class T>
class OnlinePnPNet {
 public:
  OnlinePnPNet(PnPNet<T>& model, const DetectionGrid& grid, const DecodeConfig& decode, double forecast_step_s)
      : model_(model), tracker_(model, grid, decode, TrackingLossConfig{}, forecast_step_s) {}
  std::vector<TrackReport> step(const OccupiedVoxels& voxels, const TrackerFrame& frame) {
    NoGradGuard no_grad;
    TrackerFrame online = frame;
    online.labels = nullptr;
    return tracker_.step(model_.forward_with_features(voxels), online);
  }
  void reset() { tracker_.reset(); }
  const TrackerCounters& counters() const { return tracker_.counters(); }

 private:
  PnPNet<T>& model_;
  OnlineTracker<T> tracker_;
};

}  // namespace pnp
