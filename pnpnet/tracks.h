// Tracks over time, shared by the trackers (the KF baseline, PnPNet's learned tracker):
//   * TrackSet: tracks with ids, their boxes and scores frame by frame in a global frame, hits,
//     consecutive misses and the last-update time, and the lifecycle: a track is born tentative,
//     confirmed after `birth_hits` frames with a detection, coasts (kept without one) and dies
//     after `max_misses` consecutive frames without one (a tentative track dies at its first miss).
//   * match_to_ground_truth: which ground-truth object each box of a frame stands for (assignment
//     on centre distance with a gate, per class), the identity a detection or a track carries in
//     training and in the evaluation of identities.
#pragma once

#include <cstdint>
#include <vector>

#include "data/frames.h"
#include "pnpnet/box_geometry.h"

namespace pnp {

// One frame of a track, in the global frame.
struct TrackState {
  int64_t timestamp_us = 0;
  BevBox box;             // global x, y, yaw; width, length
  double vx = 0, vy = 0;  // estimated velocity, m/s (global axes)
  double score = 0;       // the track's confidence at this frame
  bool observed = false;  // updated from a detection (false: coasted)
};

struct Track {
  int64_t id = 0;
  int32_t class_index = 0;
  std::vector<TrackState> states;  // every frame since birth, in time order
  int64_t hits = 0;                // frames with a detection
  int64_t misses = 0;              // consecutive frames without one, up to now
  bool confirmed = false;
  Row identity = kNone;  // the ground-truth instance it stands for (kNone: none known)
  const TrackState& last() const { return states.back(); }
  int64_t last_update_us() const;  // the time of its last detection
};

struct TrackLifecycleConfig {
  int64_t birth_hits = 1;   // frames with a detection before a track is confirmed (output)
  int64_t max_misses = 30;  // consecutive frames without one before a confirmed track ends (3 s at 10 Hz; measured below)
  void validate() const;
};

class TrackSet {
 public:
  explicit TrackSet(TrackLifecycleConfig config = {});
  // A new track (tentative unless birth_hits is 1) from its first observed state; the next id.
  Track& start(int32_t class_index, const TrackState& first);
  // A frame of a track: with a detection (observed) or coasted.
  void observe(Track& track, const TrackState& state);
  void coast(Track& track, const TrackState& state);
  // Removes the tracks that have ended (misses past their limit); returns them.
  std::vector<Track> prune();
  std::vector<Track>& tracks() { return tracks_; }
  const std::vector<Track>& tracks() const { return tracks_; }
  const TrackLifecycleConfig& config() const { return config_; }

 private:
  TrackLifecycleConfig config_;
  std::vector<Track> tracks_;
  int64_t next_id_ = 0;
};

// A box of one frame in the frame's ego coordinates, with its class.
struct ClassBox {
  int32_t class_index = 0;
  BevBox box;
};

// For each box, the instance of the ground-truth label it stands for (kNone when none within
// `gate_m`): per class, the assignment of least total centre distance among pairs closer than the
// gate (pnpnet/assignment.h), over the labels of that class.
std::vector<Row> match_to_ground_truth(const std::vector<ClassBox>& boxes, const std::vector<BoxLabel>& labels, double gate_m);

}  // namespace pnp
