// Pictures of the online tracker (pnp_track --render): a bird's-eye view of one frame in its ego
// coordinates (x forward = up, y left = left) with the LiDAR points, the ground-truth boxes (thin
// grey), the tracks as boxes coloured by id with their recent history as a trail and their
// forecasts drawn ahead (a dot per forecast waypoint), and each track's id and score.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "autograd/tensor.h"
#include "data/frames.h"
#include "data/image.h"
#include "pnpnet/online_tracker.h"

namespace pnp {

// The tracks' recent centres in the world frame, by id (the trails of the renders).
class TrackHistory {
 public:
  explicit TrackHistory(size_t keep) : keep_(keep) {}  // keep: the frames of a trail
  void add(const std::vector<TrackReport>& tracks);    // a frame's tracks; forgets ids that ended
  const std::vector<std::array<double, 2>>& trail(int64_t id) const;

 private:
  size_t keep_;
  std::map<int64_t, std::vector<std::array<double, 2>>> trails_;
};

struct RenderOptions {
  double range_m = 50;  // from the ego to the picture's edge
  int pixels = 800;
  double trail_s = 2;            // the history drawn behind a track
  double forecast_step_s = 0.5;  // the forecast waypoints' spacing (the config's predict.step_s), for the legend
};

// points [N, >= 3] ego x, y, z; labels of the frame (ego); to_ego maps world positions (the trails).
Image render_tracking_frame(const Tensor<float>& points, const std::vector<BoxLabel>& labels, const std::vector<TrackReport>& tracks,
                            const TrackHistory& history, const Pose2& to_ego, const std::string& title, const RenderOptions& options);

}  // namespace pnp
