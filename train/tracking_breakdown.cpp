// The causes of a tracker's errors; see tracking_breakdown.h (Note [Tracking error causes]).
#include "train/tracking_breakdown.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <unordered_map>
#include <unordered_set>

#include "train/clear_mot.h"

namespace pnp {

namespace {

const char* const kFpCauses[] = {"duplicate", "off_object", "object_without_points", "past_object", "false_track", "before_object"};
const char* const kIdsCauses[] = {"swap", "duplicate_took_over", "replaced", "reborn"};
const char* const kFnCauses[] = {"below_threshold", "taken_by_another", "never_tracked", "not_yet_tracked", "track_lost"};

// One frame of one class as the matching saw it, and its events.
struct MatchedFrame {
  size_t index = 0;  // into the scene's keyframes
  std::vector<const MetricBox*> gt, pred;
  std::vector<int64_t> object_hypothesis, switched_from;  // [gt] (MotAccumulator::last_object_hypothesis / last_switched_from)
};

std::vector<MatchedFrame> match_scene(const SceneTracks& scene, int32_t cls, double threshold, double max_distance) {
  MotAccumulator acc;
  KeyframeMatch k;
  std::vector<MatchedFrame> out;
  for (size_t f = 0; f < scene.gt.size(); ++f) {
    if (!match_keyframe(acc, scene, f, cls, threshold, max_distance, k)) continue;
    out.push_back({f, k.gt, k.pred, acc.last_object_hypothesis(), acc.last_switched_from()});
  }
  return out;
}

bool within(const MetricBox& a, const MetricBox& b, double distance) { return devkit_distance(a, b) < distance; }

// The causes of one scene's errors (Note [Tracking error causes]).
void scene_causes(const SceneTracks& scene, int32_t cls, double threshold, double max_distance, ErrorCauses& out) {
  const std::vector<MatchedFrame> frames = match_scene(scene, cls, threshold, max_distance);
  std::unordered_map<int64_t, size_t> first_seen, last_seen, object_first_match;  // hypothesis / object id -> frame index
  std::unordered_set<int64_t> hypothesis_matched;                                 // hypotheses matched somewhere in the scene
  for (const MatchedFrame& m : frames) {
    for (const MetricBox* p : m.pred) first_seen.try_emplace(p->id, m.index), last_seen[p->id] = m.index;
    for (size_t i = 0; i < m.gt.size(); ++i)
      if (m.object_hypothesis[i] >= 0) {
        hypothesis_matched.insert(m.pred[size_t(m.object_hypothesis[i])]->id);
        object_first_match.try_emplace(m.gt[i]->id, m.index);
      }
  }
  std::unordered_map<int64_t, int64_t> last_object;  // hypothesis -> the object it was last matched to (earlier frames)
  for (const MatchedFrame& m : frames) {
    const auto& hidden = scene.hidden[m.index];
    auto hidden_object = [&](int64_t id) {
      return std::any_of(hidden.begin(), hidden.end(), [&](const MetricBox& b) { return b.cls == cls && b.id == id; });
    };
    std::vector<uint8_t> pred_matched(m.pred.size(), 0);
    for (size_t i = 0; i < m.gt.size(); ++i)
      if (m.object_hypothesis[i] >= 0) pred_matched[size_t(m.object_hypothesis[i])] = 1;
    for (size_t j = 0; j < m.pred.size(); ++j) {
      if (pred_matched[j]) continue;
      const MetricBox& p = *m.pred[j];
      std::string cause;
      for (size_t i = 0; i < m.gt.size() && cause.empty(); ++i)
        if (m.object_hypothesis[i] >= 0 && within(*m.gt[i], p, max_distance)) cause = "duplicate";
      const auto last = last_object.find(p.id);
      if (!cause.empty()) {
      } else if (last != last_object.end()) {
        const bool present = std::any_of(m.gt.begin(), m.gt.end(), [&](const MetricBox* g) { return g->id == last->second; });
        cause = present ? "off_object" : hidden_object(last->second) ? "object_without_points" : "past_object";
      } else {
        bool near_unmatched = false, near_hidden = false;
        for (size_t i = 0; i < m.gt.size(); ++i) near_unmatched |= m.object_hypothesis[i] < 0 && within(*m.gt[i], p, 2 * max_distance);
        for (const MetricBox& h : hidden) near_hidden |= h.cls == cls && within(h, p, max_distance);
        cause = near_unmatched                        ? "off_object"
                : near_hidden                         ? "object_without_points"
                : hypothesis_matched.count(p.id) == 0 ? "false_track"
                                                      : "before_object";
      }
      ++out.fp[cause];
    }
    for (size_t i = 0; i < m.gt.size(); ++i) {
      const MetricBox& g = *m.gt[i];
      if (m.switched_from[i] >= 0) {
        const int64_t now = m.pred[size_t(m.object_hypothesis[i])]->id, before = m.switched_from[i];
        const auto last = last_object.find(now);
        const bool before_here = std::any_of(m.pred.begin(), m.pred.end(), [&](const MetricBox* p) { return p->id == before; });
        const bool before_lives_on = before_here || last_seen.at(before) > m.index;  // here, or back later
        const char* cause = last != last_object.end() && last->second != g.id ? "swap"
                            : before_lives_on                                 ? "duplicate_took_over"
                            : first_seen.at(now) <= last_seen.at(before)      ? "replaced"
                                                                              : "reborn";
        ++out.ids[cause];
      } else if (m.object_hypothesis[i] < 0) {
        bool below = false, taken = false;
        for (const MetricBox& p : scene.pred[m.index])
          below |= p.cls == cls && !std::isnan(threshold) && p.score < threshold && within(g, p, max_distance);
        for (const MetricBox* p : m.pred) taken |= within(g, *p, max_distance);
        const auto first = object_first_match.find(g.id);
        const char* cause = below                               ? "below_threshold"
                            : taken                             ? "taken_by_another"
                            : first == object_first_match.end() ? "never_tracked"
                            : first->second > m.index           ? "not_yet_tracked"
                                                                : "track_lost";
        ++out.fn[cause];
      }
    }
    for (size_t i = 0; i < m.gt.size(); ++i)
      if (m.object_hypothesis[i] >= 0) last_object[m.pred[size_t(m.object_hypothesis[i])]->id] = m.gt[i]->id;
  }
}

}  // namespace

void ErrorCauses::add(const ErrorCauses& other, int64_t times) {
  for (const auto& [k, v] : other.fp) fp[k] += v * times;
  for (const auto& [k, v] : other.ids) ids[k] += v * times;
  for (const auto& [k, v] : other.fn) fn[k] += v * times;
}

ErrorCauses tracking_error_causes(const std::vector<SceneTracks>& scenes, int32_t cls, double threshold, double max_distance_m) {
  ErrorCauses out;
  for (const SceneTracks& s : scenes) scene_causes(s, cls, threshold, max_distance_m, out);
  return out;
}

nlohmann::ordered_json error_causes_json(const ErrorCauses& causes) {
  nlohmann::ordered_json out;
  auto section = [](const std::map<std::string, int64_t>& counts, const auto& names) {
    nlohmann::ordered_json s;
    int64_t total = 0;
    for (const char* name : names) {
      const auto it = counts.find(name);
      s[name] = it == counts.end() ? 0 : it->second;
      total += s[name].template get<int64_t>();
    }
    s["total"] = total;
    return s;
  };
  out["fp"] = section(causes.fp, kFpCauses);
  out["ids"] = section(causes.ids, kIdsCauses);
  out["fn"] = section(causes.fn, kFnCauses);
  return out;
}

double roc_auc(const std::vector<double>& scores, const std::vector<uint8_t>& positive) {
  std::vector<size_t> order(scores.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return scores[a] < scores[b]; });
  double rank_sum = 0, positives = 0;  // the positives' mid-ranks (1-based)
  for (size_t k = 0; k < order.size();) {
    size_t end = k;
    while (end < order.size() && scores[order[end]] == scores[order[k]]) ++end;
    const double mid = 0.5 * double(k + 1 + end);
    for (size_t i = k; i < end; ++i)
      if (positive[order[i]]) rank_sum += mid, positives += 1;
    k = end;
  }
  const double negatives = double(scores.size()) - positives;
  if (positives == 0 || negatives == 0) return std::nan("");
  return (rank_sum - positives * (positives + 1) / 2) / (positives * negatives);
}

namespace {

nlohmann::ordered_json separation_of(const std::vector<const ScoredTrackBox*>& boxes) {
  std::vector<uint8_t> truth;
  std::vector<double> tracker, detection, fused;
  std::unordered_map<std::string, std::array<double, 4>> sums;  // track -> tracker, detection, fused, count
  for (const ScoredTrackBox* b : boxes) {
    truth.push_back(b->truth);
    tracker.push_back(b->tracker), detection.push_back(b->detection);
    fused.push_back(fused_score(b->detection, b->tracker));
    auto& s = sums[b->track];
    s[0] += b->tracker, s[1] += b->detection, s[2] += fused.back(), s[3] += 1;
  }
  std::vector<double> tracker_mean, detection_mean, fused_mean;
  for (const ScoredTrackBox* b : boxes) {
    const auto& s = sums[b->track];
    tracker_mean.push_back(s[0] / s[3]), detection_mean.push_back(s[1] / s[3]), fused_mean.push_back(s[2] / s[3]);
  }
  auto value = [](double v) { return std::isnan(v) ? nlohmann::ordered_json(nullptr) : nlohmann::ordered_json(v); };
  nlohmann::ordered_json out;
  out["boxes"] = boxes.size();
  out["true"] = std::count(truth.begin(), truth.end(), uint8_t(1));
  out["auc"] = {{"tracker", value(roc_auc(tracker, truth))},
                {"detection", value(roc_auc(detection, truth))},
                {"fused", value(roc_auc(fused, truth))},
                {"tracker_track_mean", value(roc_auc(tracker_mean, truth))},
                {"detection_track_mean", value(roc_auc(detection_mean, truth))},
                {"fused_track_mean", value(roc_auc(fused_mean, truth))}};
  return out;
}

}  // namespace

nlohmann::ordered_json score_separation(const std::vector<ScoredTrackBox>& boxes, int32_t class_index) {
  std::vector<const ScoredTrackBox*> all, observed;
  for (const ScoredTrackBox& b : boxes)
    if (b.class_index == class_index) {
      all.push_back(&b);
      if (b.observed) observed.push_back(&b);
    }
  nlohmann::ordered_json out = separation_of(all);
  out["observed"] = separation_of(observed);
  return out;
}

}  // namespace pnp
