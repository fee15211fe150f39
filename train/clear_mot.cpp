// The CLEAR-MOT accumulator and its metrics; see clear_mot.h.
#include "train/clear_mot.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "autograd/error.h"
#include "pnpnet/assignment.h"

namespace pnp {

namespace {
const double kNaN = std::numeric_limits<double>::quiet_NaN();
}  // namespace

void MotAccumulator::next_scene() {
  matched_to_.clear();
  object_index_.clear();
}

void MotAccumulator::update(const std::vector<int64_t>& objects, const std::vector<int64_t>& hypotheses,
                            const std::vector<double>& distances) {
  const size_t n = objects.size(), m = hypotheses.size();
  PNP_CHECK(distances.size() == n * m, "MotAccumulator: ", distances.size(), " distances for ", n, " objects x ", m, " hypotheses");
  PNP_CHECK(n + m > 0, "MotAccumulator: a frame with neither objects nor hypotheses (the devkit skips those)");
  std::vector<uint8_t> object_done(n, 0), hypothesis_done(m, 0);
  std::vector<Event> event(n, Event::Miss);
  std::vector<double> distance(n, kNaN);
  last_matches_.clear();
  last_object_hypothesis_.assign(n, -1);
  last_switched_from_.assign(n, -1);
  // 1. Carry forward: an object takes its last matched hypothesis again where it may.
  if (n * m > 0)
    for (size_t i = 0; i < n; ++i) {
      const auto it = matched_to_.find(objects[i]);
      if (it == matched_to_.end()) continue;
      size_t j = 0;
      while (j < m && (hypothesis_done[j] || hypotheses[j] != it->second)) ++j;
      if (j == m || !std::isfinite(distances[i * m + j])) continue;
      object_done[i] = hypothesis_done[j] = 1;
      event[i] = Event::Match, distance[i] = distances[i * m + j];
      last_matches_.push_back(hypotheses[j]);
      last_object_hypothesis_[i] = int64_t(j);
    }
  // 2. The rest by least total distance, over the objects and hypotheses that still have a pair
  // within the gate (a compact problem: most frames leave few after step 1).
  if (n * m > 0) {
    std::vector<size_t> rows, cols;
    for (size_t i = 0; i < n; ++i)
      if (!object_done[i])
        for (size_t j = 0; j < m; ++j)
          if (!hypothesis_done[j] && std::isfinite(distances[i * m + j])) {
            rows.push_back(i);
            break;
          }
    for (size_t j = 0; j < m; ++j)
      if (!hypothesis_done[j])
        for (size_t i : rows)
          if (std::isfinite(distances[i * m + j])) {
            cols.push_back(j);
            break;
          }
    AssignmentProblem p;
    p.rows = int64_t(rows.size()), p.cols = int64_t(cols.size());
    for (size_t i : rows)
      for (size_t j : cols) p.cost.push_back(distances[i * m + j]);  // NaN = may not pair
    const Assignment a = solve_assignment(p);
    for (size_t r = 0; r < rows.size(); ++r) {
      if (a.row_to_col[r] < 0) continue;
      const size_t i = rows[r], j = cols[size_t(a.row_to_col[r])];
      const auto it = matched_to_.find(objects[i]);
      const bool is_switch = it != matched_to_.end() && it->second != hypotheses[j];
      object_done[i] = hypothesis_done[j] = 1;
      event[i] = is_switch ? Event::Switch : Event::Match, distance[i] = distances[i * m + j];
      last_object_hypothesis_[i] = int64_t(j);
      if (is_switch) last_switched_from_[i] = it->second;
      matched_to_[objects[i]] = hypotheses[j];
      if (!is_switch) last_matches_.push_back(hypotheses[j]);
    }
  }
  // 3. Misses and false positives; one event a frame per object.
  for (size_t i = 0; i < n; ++i) {
    auto [it, inserted] = object_index_.emplace(objects[i], objects_.size());
    if (inserted) objects_.emplace_back();
    ObjectEvents& o = objects_[it->second];
    o.frames.push_back(frame_);
    o.events.push_back(event[i]);
    if (event[i] == Event::Miss) {
      ++misses_;
    } else {
      (event[i] == Event::Match ? matches_ : switches_) += 1;
      distance_sum_ += distance[i];
    }
  }
  for (size_t j = 0; j < m; ++j) false_positives_ += !hypothesis_done[j];
  ++frame_;
}

MotMetrics MotAccumulator::metrics() const {
  MotMetrics r;
  r.frames = frame_;
  r.matches = matches_, r.switches = switches_, r.false_positives = false_positives_, r.misses = misses_;
  r.objects = matches_ + switches_ + misses_;
  const double objects = double(r.objects), detections = double(matches_ + switches_);
  r.recall = detections / objects;  // motmetrics' quiet_divide: NaN for 0 / 0
  const double recall_matches = double(matches_) / objects;
  const double nominator = double(misses_ + switches_ + false_positives_) - (1 - recall_matches) * objects;
  const double denominator = recall_matches * objects;
  r.motar = denominator == 0 ? kNaN : std::max(0.0, 1 - 1.0 * nominator / denominator);
  r.mota = std::max(0.0, 1. - double(misses_ + switches_ + false_positives_) / objects);
  r.motp = detections == 0 ? kNaN : distance_sum_ / detections;
  r.faf = double(false_positives_) / double(frame_) * 100;
  double tid = 0, lgd = 0;
  int64_t tracked_objects = 0;
  for (const ObjectEvents& o : objects_) {
    int64_t tracked = 0;
    for (Event e : o.events) tracked += e != Event::Miss;
    const double ratio = double(tracked) / double(o.events.size());
    r.mostly_tracked += ratio >= 0.8;
    r.mostly_lost += ratio < 0.2;
    if (tracked == 0) continue;  // TID and LGD average over the objects tracked at least once
    ++tracked_objects;
    size_t first = 0, last = o.events.size() - 1;
    while (o.events[first] == Event::Miss) ++first;
    while (o.events[last] == Event::Miss) --last;
    for (size_t k = first + 1; k <= last; ++k) r.fragmentations += o.events[k] == Event::Miss && o.events[k - 1] != Event::Miss;
    tid += double(o.frames[first] - o.frames.front()) * 0.5;
    // The longest run of frame ids from the object's first to its last event without a match.
    int64_t gap = 0, run = 0;
    size_t k = 0;
    for (int64_t f = o.frames.front(); f <= o.frames.back(); ++f) {
      while (k < o.frames.size() && o.frames[k] < f) ++k;
      const bool matched = k < o.frames.size() && o.frames[k] == f && o.events[k] != Event::Miss;
      if (matched) {
        gap = std::max(gap, run), run = 0;
      } else {
        ++run;
      }
    }
    gap = std::max(gap, run);
    lgd += double(gap) * 0.5;
  }
  r.tid = tracked_objects == 0 ? kNaN : tid / double(tracked_objects);
  r.lgd = tracked_objects == 0 ? kNaN : lgd / double(tracked_objects);
  return r;
}

}  // namespace pnp
