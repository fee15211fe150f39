// Track sets and the matching to ground truth; see tracks.h.
#include "pnpnet/tracks.h"

#include <cmath>

#include "autograd/error.h"
#include "pnpnet/assignment.h"

namespace pnp {

int64_t Track::last_update_us() const {
  for (auto it = states.rbegin(); it != states.rend(); ++it)
    if (it->observed) return it->timestamp_us;
  return states.empty() ? 0 : states.front().timestamp_us;
}

void TrackLifecycleConfig::validate() const {
  PNP_CHECK(birth_hits >= 1, "'tracker.lifecycle.birth_hits' must be >= 1, got ", birth_hits);
  PNP_CHECK(max_misses >= 0, "'tracker.lifecycle.max_misses' must be >= 0, got ", max_misses);
}

TrackSet::TrackSet(TrackLifecycleConfig config) : config_(config) { config_.validate(); }

Track& TrackSet::start(int32_t class_index, const TrackState& first) {
  Track t;
  t.id = next_id_++;
  t.class_index = class_index;
  tracks_.push_back(std::move(t));
  observe(tracks_.back(), first);
  return tracks_.back();
}

void TrackSet::observe(Track& track, const TrackState& state) {
  track.states.push_back(state);
  track.states.back().observed = true;
  ++track.hits;
  track.misses = 0;
  if (track.hits >= config_.birth_hits) track.confirmed = true;
}

void TrackSet::coast(Track& track, const TrackState& state) {
  track.states.push_back(state);
  track.states.back().observed = false;
  ++track.misses;
}

std::vector<Track> TrackSet::prune() {
  std::vector<Track> ended, alive;
  for (Track& t : tracks_) {
    const bool ends = t.confirmed ? t.misses > config_.max_misses : t.misses > 0;
    (ends ? ended : alive).push_back(std::move(t));
  }
  tracks_ = std::move(alive);
  return ended;
}

std::vector<Row> match_to_ground_truth(const std::vector<ClassBox>& boxes, const std::vector<BoxLabel>& labels, double gate_m) {
  std::vector<Row> out(boxes.size(), kNone);
  int32_t max_class = -1;
  for (const ClassBox& b : boxes) max_class = std::max(max_class, b.class_index);
  for (int32_t c = 0; c <= max_class; ++c) {
    std::vector<size_t> rows, cols;
    for (size_t i = 0; i < boxes.size(); ++i)
      if (boxes[i].class_index == c) rows.push_back(i);
    for (size_t j = 0; j < labels.size(); ++j)
      if (labels[j].class_index == c) cols.push_back(j);
    if (rows.empty() || cols.empty()) continue;
    AssignmentProblem p;
    p.rows = int64_t(rows.size()), p.cols = int64_t(cols.size());
    for (size_t i : rows)
      for (size_t j : cols) {
        const double d = std::hypot(boxes[i].box.x - labels[j].x, boxes[i].box.y - labels[j].y);
        p.cost.push_back(d < gate_m ? d : std::numeric_limits<double>::infinity());
      }
    const Assignment a = solve_assignment(p);
    for (size_t r = 0; r < rows.size(); ++r)
      if (a.row_to_col[r] >= 0) out[rows[r]] = labels[cols[size_t(a.row_to_col[r])]].instance;
  }
  return out;
}

}  // namespace pnp
