// PnPNet's online loop, second half of a frame: trajectory refinement, the tracks' NMS and top M,
// motion forecasts, and the losses of refinement and forecasting; see online_tracker.h.
#include <algorithm>
#include <bit>
#include <cmath>

#include "autograd/error.h"
#include "autograd/ops/elementwise.h"
#include "autograd/ops/index_ops.h"
#include "autograd/ops/linalg.h"
#include "autograd/ops/loss.h"
#include "autograd/ops/reduce.h"
#include "autograd/ops/shape_ops.h"
#include "pnpnet/online_tracker.h"
#include "pnpnet/online_tracker_detail.h"

namespace pnp {

using detail::zero_loss;

template <class T>
Var<T> OnlineTracker<T>::hinge(const Var<T>& scores, const std::vector<std::array<int64_t, 2>>& pairs, const std::string& name,
                               DecisionLog& log) const {
  const int64_t P = int64_t(pairs.size());
  if (P == 0) return zero_loss<T>();
  std::vector<int64_t> pos, neg;
  for (const auto& [a, b] : pairs) pos.push_back(a), neg.push_back(b);
  const Var<T> terms = loss_.margin - (index_select(scores, 0, IndexTensor::from_data({P}, pos)) -
                                       index_select(scores, 0, IndexTensor::from_data({P}, neg)));  // [P]
  const std::vector<int64_t> active = log.decide(frame_, name, [&] {
    std::vector<int64_t> on;
    for (int64_t p = 0; p < P; ++p) on.push_back(terms.value().data()[p] > 0 ? 1 : 0);
    return on;
  });
  Tensor<T> mask = Tensor<T>::zeros({P});  // [P] 1 where the hinge is active
  for (int64_t p = 0; p < P; ++p) mask.data()[p] = T(active[size_t(p)]);
  return sum(terms * Var<T>(mask)) * (1.0 / double(P));  // the mean of max(0, m - (a_pos - a_neg)) over the pairs
}

template <class T>
const BoxLabel* OnlineTracker<T>::truth(int64_t frame, Row instance) const {
  if (instance == kNone) return nullptr;
  for (const MemoryFrame<T>& m : memory_)
    if (m.frame == frame)
      for (const BoxLabel& b : m.labels)
        if (b.instance == instance) return &b;
  return nullptr;
}

template <class T>
std::vector<TrackReport> OnlineTracker<T>::refine_and_forecast(DecisionLog& log) {
  const int64_t M = int64_t(tracks_.size());
  if (M == 0) {
    if (training_)
      for (const char* name : {"refine_score", "refine_reg", "predict"}) losses_.emplace_back(name, zero_loss<T>());
    return {};
  }
  const Var<T> h = trajectory_features(tracks_);  // [M, H], frame t included
  Refinement<T> refinement = model_.heads().refine(h);
  // tracking.score_feature_detached: the score from MLP_refine over h off the tape, so the score
  // loss reaches MLP_refine (and the residual's header logit) but not h (hypotheses 2 and 3); the
  // offsets keep h's gradient.
  if (config_.score_feature_detached) refinement.score = model_.heads().refine(h.detach()).score;
  const Var<T> score = apply_refinement(refinement);  // [M]
  if (training_) refinement_losses(score, log);
  const std::vector<int64_t> kept = keep_tracks(log);
  const int64_t K = int64_t(kept.size());
  std::vector<OnlineTrack<T>> survivors;
  for (int64_t m : kept) survivors.push_back(tracks_[size_t(m)]);
  count_removed(kept);
  tracks_ = std::move(survivors);
  if (K == 0) {
    if (training_) losses_.emplace_back("predict", zero_loss<T>());
    return {};
  }
  // Forecasts: the next W positions, frame t's ego coordinates, from the current (refined) one
  // moved on at the track's velocity (Note [Forecast on velocity]).
  const Pose2 to_ego = memory_.back().info.to_world.inverse();
  const Var<T> delta = model_.heads().forecast(index_select(h, 0, IndexTensor::from_data({K}, kept)));  // [K, W, 2]
  const int64_t W = delta.size(1);
  Var<T> current = reshape(last_positions(tracks_, to_ego), {K, 1, 2});  // [K, 1, 2]
  if (config_.forecast_detached_origin)
    current = Var<T>(current.value());  // Note [Forecast on velocity]: L_predict leaves the positions alone
  Var<T> forecast = current + delta;    // [K, W, 2]
  if (config_.forecast_velocity_frames > 0) {
    Tensor<T> times = Tensor<T>::zeros({1, W, 1});  // [1, W, 1] seconds ahead
    for (int64_t s = 0; s < W; ++s) times.data()[s] = T(double(s + 1) * forecast_step_s_);
    Tensor<T> motion;  // [K, W, 2] off the tape
    {
      NoGradGuard off_the_tape;
      const Var<T> velocity = to_ego.rotate(velocities(tracks_, config_.forecast_velocity_frames));  // [K, 2] frame t's axes
      motion = (reshape(velocity, {K, 1, 2}) * Var<T>(times)).value();
    }
    forecast = current + Var<T>(motion) + delta;
  }
  if (training_) losses_.emplace_back("predict", predict_loss(forecast));
  return reports(forecast);
}

template <class T>
Var<T> OnlineTracker<T>::velocities(const std::vector<OnlineTrack<T>>& tracks, int64_t frames) const {
  std::vector<Var<T>> rows;  // per track: [1, 2] world axes, m/s
  for (const OnlineTrack<T>& t : tracks) {
    const auto& w = t.waypoints;
    const size_t n = std::min<size_t>(size_t(frames), w.size()), first = w.size() - n;
    std::vector<double> seconds;  // [n] from the last waypoint
    for (size_t k = first; k < w.size(); ++k) seconds.push_back(1e-6 * double(w[k].timestamp_us - w.back().timestamp_us));
    const std::vector<double> weight = detail::slope_weights(seconds);
    if (std::all_of(weight.begin(), weight.end(), [](double x) { return x == 0; })) {  // a newborn, or no spread in time: 0
      rows.push_back(Var<T>(Tensor<T>::zeros({1, 2})));
      continue;
    }
    std::vector<Var<T>> positions;  // n x [1, 2]
    for (size_t k = first; k < w.size(); ++k) positions.push_back(w[k].position);
    const std::vector<T> row(weight.begin(), weight.end());                                            // [1, n]
    rows.push_back(matmul(Var<T>(Tensor<T>::from_data({1, int64_t(n)}, row)), concat(positions, 0)));  // [1, 2]
  }
  return concat(rows, 0);  // [M, 2]
}

template <class T>
Var<T> OnlineTracker<T>::apply_refinement(const Refinement<T>& refinement) {
  const TrackerFrame& info = memory_.back().info;
  const int64_t M = int64_t(tracks_.size()), T0 = config_.heads.refine_waypoints;
  std::vector<Var<T>>
      base;  // per track: [1] the header's logit at its observation (tracking.sot_score_detached: off the tape at SOT cells)
  for (const OnlineTrack<T>& t : tracks_) {
    const Waypoint<T>& w = t.waypoints.back();
    base.push_back(config_.sot_score_detached && w.from_sot ? w.logit.detach() : w.logit);
  }
  Var<T> score = refinement.score;  // [M] the tracks' new logits
  if (!config_.rescore)             // Note [Ablation switches]: the observation's score
    score = concat(base, 0);
  else if (config_.residual_score)
    score = score + concat(base, 0);
  const Var<T> offsets = info.to_world.rotate(reshape(refinement.offsets, {M * T0, 2}));  // [M T0, 2] world axes
  for (int64_t m = 0; m < M; ++m) {
    tracks_[size_t(m)].score = 1.0 / (1.0 + std::exp(-double(score.value().data()[m])));
    if (!config_.refine_offsets) continue;
    auto& w = tracks_[size_t(m)].waypoints;
    const int64_t n = std::min<int64_t>(T0, int64_t(w.size()));
    for (int64_t k = 0; k < n; ++k) {  // offsets[m, T0 - 1] moves the current waypoint, offsets[m, T0 - 1 - k] the k-th before it
      Waypoint<T>& wp = w[w.size() - 1 - size_t(k)];
      wp.position = wp.position + index_select(offsets, 0, IndexTensor::from_data({1}, {m * T0 + T0 - 1 - k}));
      wp.box.x = double(wp.position.value().data()[0]), wp.box.y = double(wp.position.value().data()[1]);
    }
  }
  return score;
}

template <class T>
double OnlineTracker<T>::nms_rank(const OnlineTrack<T>& track) const {
  // Scores lie in (0, 1): with tracking.nms_prefers_older every track born before this frame ranks above every newborn.
  return track.score + (config_.nms_prefers_older && track.length > 1 ? 1.0 : 0.0);
}

template <class T>
std::vector<int64_t> OnlineTracker<T>::keep_tracks(DecisionLog& log) const {
  // Rank by the new score, rotated NMS and the top M within each class.
  return log.decide(frame_, "keep", [&] {
    std::vector<int64_t> keep;
    for (int64_t c = 0; c < classes_; ++c) {
      std::vector<int64_t> members;
      std::vector<BevBox> boxes;
      std::vector<double> scores;
      for (int64_t m = 0; m < int64_t(tracks_.size()); ++m)
        if (tracks_[size_t(m)].class_index == c)
          members.push_back(m), boxes.push_back(tracks_[size_t(m)].waypoints.back().box), scores.push_back(nms_rank(tracks_[size_t(m)]));
      for (int64_t k : rotated_nms(boxes, scores, config_.nms_iou, config_.max_tracks)) keep.push_back(members[size_t(k)]);
    }
    return keep;
  });
}

template <class T>
void OnlineTracker<T>::count_removed(const std::vector<int64_t>& kept) {
  std::vector<uint8_t> is_kept(tracks_.size(), 0);
  for (int64_t m : kept) is_kept[size_t(m)] = 1;
  for (size_t m = 0; m < tracks_.size(); ++m) {
    if (is_kept[m]) continue;
    const OnlineTrack<T>& o = tracks_[m];
    int64_t by = -1;  // the longest kept track that overlaps it
    for (int64_t k : kept)
      if (tracks_[size_t(k)].class_index == o.class_index &&
          bev_iou(o.waypoints.back().box, tracks_[size_t(k)].waypoints.back().box) > config_.nms_iou &&
          (by < 0 || tracks_[size_t(k)].length > tracks_[size_t(by)].length))
        by = k;
    if (by < 0)
      ++counters_.ended_top_m;
    else
      ++(tracks_[size_t(by)].length < o.length ? counters_.ended_nms_by_younger : counters_.ended_nms_by_older);
  }
}

template <class T>
std::vector<TrackReport> OnlineTracker<T>::reports(const Var<T>& forecast) const {
  const TrackerFrame& info = memory_.back().info;
  const Pose2 to_ego = info.to_world.inverse();
  const int64_t W = forecast.size(1);
  std::vector<TrackReport> out;
  for (size_t k = 0; k < tracks_.size(); ++k) {
    const OnlineTrack<T>& t = tracks_[k];
    TrackReport r;
    r.id = t.id, r.class_index = t.class_index, r.score = t.score, r.length = t.length, r.from_sot = t.waypoints.back().from_sot;
    r.detection_score = 1.0 / (1.0 + std::exp(-double(t.waypoints.back().logit.value().data()[0])));
    r.box_world = t.waypoints.back().box;
    r.box_ego = to_ego.apply(r.box_world);
    if (t.waypoints.size() >= 2 && info.dt_s > 0) {
      const Waypoint<T>& before = t.waypoints[t.waypoints.size() - 2];
      const BevBox prev = to_ego.apply(before.box);
      // Over the time between the two positions: a frame step, or longer for a track that waited for a match.
      const double dt = before.frame == frame_ - 1 ? info.dt_s : 1e-6 * double(info.timestamp_us - before.timestamp_us);
      r.vx_ego = (r.box_ego.x - prev.x) / dt, r.vy_ego = (r.box_ego.y - prev.y) / dt;
    }
    for (int64_t s = 0; s < W; ++s) {
      const double x = double(forecast.value().at({int64_t(k), s, 0})), y = double(forecast.value().at({int64_t(k), s, 1}));
      r.forecast_ego.push_back({x, y});
      r.forecast_world.push_back(info.to_world.apply(x, y));
    }
    out.push_back(std::move(r));
  }
  return out;
}

template <class T>
std::vector<double> OnlineTracker<T>::score_labels() const {
  const Pose2 to_ego = memory_.back().info.to_world.inverse();
  std::vector<double> label(tracks_.size(), 0.0);
  for (size_t m = 0; m < tracks_.size(); ++m)
    if (const BoxLabel* gt = truth(frame_, tracks_[m].identity)) {
      const BevBox box = to_ego.apply(tracks_[m].waypoints.back().box);
      if (loss_.score_target == "iou")
        label[m] = bev_iou(box, BevBox{gt->x, gt->y, gt->width, gt->length, gt->yaw});
      else
        label[m] =
            std::hypot(box.x - gt->x, box.y - gt->y) < config_.identity_gate_m && (gt->has_points || loss_.score_target == "true_track")
                ? 1.0
                : 0.0;
    }
  return label;
}

template <class T>
void OnlineTracker<T>::refinement_losses(const Var<T>& score, DecisionLog& log) {
  const int64_t M = int64_t(tracks_.size()), T0 = config_.heads.refine_waypoints;
  const Pose2 to_ego = memory_.back().info.to_world.inverse();
  // A removed module has no loss (Note [Ablation switches]): the observation's score and unrefined
  // positions would otherwise train the header instead.
  if (!config_.rescore) losses_.emplace_back("refine_score", zero_loss<T>());
  // Each track's label: its current box's IoU with its object, or (tracking_loss.score_target
  // "true_track") 1 for a true track and 0 for the rest ("visible_track": true only on an object
  // with LiDAR points, the devkit's ground truth). A decision of the weights through the boxes.
  const std::vector<int64_t> labels = log.decide(frame_, "score_labels", [&] {
    std::vector<int64_t> out;  // the label's double, bit for bit
    for (double label : score_labels()) out.push_back(std::bit_cast<int64_t>(label));
    return out;
  });
  if (config_.rescore && loss_.score_loss == "bce") {
    Tensor<T> target = Tensor<T>::zeros({M});  // [M]
    for (int64_t m = 0; m < M; ++m) target.data()[m] = T(std::bit_cast<double>(labels[size_t(m)]));
    losses_.emplace_back("refine_score", M > 0 ? bce_with_logits(score, target) : zero_loss<T>());
  }
  // Score ranking (tracking_loss.score_loss "margin"): the ordered pairs of one class whose labels differ.
  const std::vector<int64_t> flat = log.decide(frame_, "score_pairs", [&] {
    std::vector<int64_t> pairs;
    if (loss_.score_loss != "margin") return pairs;
    const auto label = [&](int64_t m) { return std::bit_cast<double>(labels[size_t(m)]); };
    for (int64_t a = 0; a < M; ++a)
      for (int64_t b = 0; b < M; ++b)
        if (tracks_[size_t(a)].class_index == tracks_[size_t(b)].class_index && label(a) > label(b)) pairs.insert(pairs.end(), {a, b});
    return pairs;
  });
  std::vector<std::array<int64_t, 2>> pairs;
  for (size_t p = 0; p + 1 < flat.size(); p += 2) pairs.push_back({flat[p], flat[p + 1]});
  if (config_.rescore && loss_.score_loss == "margin") losses_.emplace_back("refine_score", hinge(score, pairs, "score_active", log));
  if (!config_.refine_offsets) {
    losses_.emplace_back("refine_reg", zero_loss<T>());
    return;
  }

  // Waypoint regression: the refined last T0 waypoints against their objects' positions at those frames.
  std::vector<Var<T>> predicted;
  std::vector<T> target;
  for (const OnlineTrack<T>& t : tracks_) {
    const int64_t n = std::min<int64_t>(T0, int64_t(t.waypoints.size()));
    for (int64_t k = 0; k < n; ++k) {
      const Waypoint<T>& wp = t.waypoints[t.waypoints.size() - 1 - size_t(k)];
      const BoxLabel* gt = truth(wp.frame, wp.identity);  // the object it stood for then, not the track's current one
      if (!gt) continue;
      const MemoryFrame<T>* at = nullptr;
      for (const MemoryFrame<T>& m : memory_)
        if (m.frame == wp.frame) at = &m;
      const auto world = at->info.to_world.apply(gt->x, gt->y);
      const auto ego = to_ego.apply(world[0], world[1]);
      predicted.push_back(wp.position);
      target.insert(target.end(), {T(ego[0]), T(ego[1])});
    }
  }
  if (predicted.empty()) {
    losses_.emplace_back("refine_reg", zero_loss<T>());
    return;
  }
  const int64_t R = int64_t(predicted.size());
  losses_.emplace_back("refine_reg", smooth_l1(to_ego.apply(concat(predicted, 0)), Tensor<T>::from_data({R, 2}, target)));
}

template <class T>
Var<T> OnlineTracker<T>::predict_loss(const Var<T>& forecast) const {
  const int64_t K = forecast.size(0), W = forecast.size(1);
  std::vector<int64_t> index;
  std::vector<T> target;
  for (int64_t k = 0; k < K; ++k) {
    const BoxLabel* gt = truth(frame_, tracks_[size_t(k)].identity);
    if (!gt) continue;
    for (int64_t s = 0; s < W && s < int64_t(gt->future.size()); ++s)
      if (gt->future_valid[size_t(s)])
        for (int64_t d = 0; d < 2; ++d) index.push_back((k * W + s) * 2 + d), target.push_back(T(gt->future[size_t(s)][size_t(d)]));
  }
  if (index.empty()) return zero_loss<T>();
  const int64_t n = int64_t(index.size());
  const Var<T> chosen = index_select(reshape(forecast, {K * W * 2}), 0, IndexTensor::from_data({n}, index));  // [n]
  return smooth_l1(chosen, Tensor<T>::from_data({n}, target));
}

// The members defined here (the class itself is instantiated in online_tracker.cpp).
#define PNP_ONLINE_TRACKER_REFINE(T)                                                                                                   \
  template Var<T> OnlineTracker<T>::hinge(const Var<T>&, const std::vector<std::array<int64_t, 2>>&, const std::string&, DecisionLog&) \
      const;                                                                                                                           \
  template const BoxLabel* OnlineTracker<T>::truth(int64_t, Row) const;                                                                \
  template std::vector<TrackReport> OnlineTracker<T>::refine_and_forecast(DecisionLog&);                                               \
  template Var<T> OnlineTracker<T>::velocities(const std::vector<OnlineTrack<T>>&, int64_t) const;                                     \
  template Var<T> OnlineTracker<T>::apply_refinement(const Refinement<T>&);                                                            \
  template double OnlineTracker<T>::nms_rank(const OnlineTrack<T>&) const;                                                             \
  template std::vector<int64_t> OnlineTracker<T>::keep_tracks(DecisionLog&) const;                                                     \
  template void OnlineTracker<T>::count_removed(const std::vector<int64_t>&);                                                          \
  template std::vector<TrackReport> OnlineTracker<T>::reports(const Var<T>&) const;                                                    \
  template std::vector<double> OnlineTracker<T>::score_labels() const;                                                                 \
  template void OnlineTracker<T>::refinement_losses(const Var<T>&, DecisionLog&);                                                      \
  template Var<T> OnlineTracker<T>::predict_loss(const Var<T>&) const;
PNP_ONLINE_TRACKER_REFINE(float)
PNP_ONLINE_TRACKER_REFINE(double)
#undef PNP_ONLINE_TRACKER_REFINE

}  // namespace pnp
