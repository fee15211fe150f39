// CLEAR-MOT bookkeeping as py-motmetrics 1.4.0 does it (motmetrics/mot.py MOTAccumulator.update),
// and the per-threshold metrics the nuScenes devkit 1.2.0 reads from its events
// (eval/tracking/metrics.py and motmetrics/metrics.py).
//
// update(objects, hypotheses, distances) for one frame:
//   1. every object that was matched before (to hypothesis h, in any earlier frame of the scene)
//      takes h again if h is in this frame and the pair may match: MATCH; objects in list order,
//      each taking the first unclaimed h of that id;
//   2. the rest are assigned by least total distance among pairs that may match (most pairs
//      first: pnpnet/assignment.h has motmetrics' semantics); a pair whose object was last matched
//      to another hypothesis is a SWITCH, else a MATCH;
//   3. unassigned objects are MISSes, unassigned hypotheses FPs.
// (motmetrics also records TRANSFER / ASCEND / MIGRATE events; no metric here reads them.)
// A frame with neither objects nor hypotheses must not be passed (the devkit skips it). Ids are
// integers, unique within a scene; next_scene() starts a new scene (motmetrics' per-scene
// accumulators, merged with offset frame ids).
#pragma once

#include <cstddef>
#include <cstdint>
#include <unordered_map>
#include <vector>

namespace pnp {

// The metrics of one threshold; NaN where motmetrics / the devkit give NaN.
struct MotMetrics {
  int64_t frames = 0, objects = 0;  // num_frames, num_objects (= GT boxes)
  int64_t matches = 0, switches = 0, false_positives = 0, misses = 0;
  int64_t mostly_tracked = 0, mostly_lost = 0, fragmentations = 0;
  double recall = 0, motar = 0, mota = 0, motp = 0, faf = 0, tid = 0, lgd = 0;
};

class MotAccumulator {
 public:
  // objects [N], hypotheses [M], distances [N, M] row-major, NaN where a pair may not match.
  void update(const std::vector<int64_t>& objects, const std::vector<int64_t>& hypotheses, const std::vector<double>& distances);
  void next_scene();
  // The events of the last update: the hypothesis ids of its MATCH events (for the devkit's
  // threshold scores).
  const std::vector<int64_t>& last_matches() const { return last_matches_; }
  // Every object's event of the last update: [N] the index into the hypotheses of its MATCH or
  // SWITCH (-1: a MISS) and, for a SWITCH, the hypothesis id it was matched to before (else -1).
  const std::vector<int64_t>& last_object_hypothesis() const { return last_object_hypothesis_; }
  const std::vector<int64_t>& last_switched_from() const { return last_switched_from_; }
  MotMetrics metrics() const;

 private:
  enum class Event : uint8_t { Match, Switch, Miss };
  struct ObjectEvents {
    std::vector<int64_t> frames;  // one event a frame, in order
    std::vector<Event> events;
  };
  std::unordered_map<int64_t, int64_t> matched_to_;        // object -> hypothesis of its last match (this scene)
  std::unordered_map<int64_t, std::size_t> object_index_;  // object id (this scene) -> into objects_
  std::vector<ObjectEvents> objects_;                      // every object of every scene
  std::vector<int64_t> last_matches_, last_object_hypothesis_, last_switched_from_;
  int64_t frame_ = 0;  // frames so far, all scenes
  int64_t matches_ = 0, switches_ = 0, false_positives_ = 0, misses_ = 0;
  double distance_sum_ = 0;  // over MATCH and SWITCH events
};

}  // namespace pnp
