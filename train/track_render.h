// Pictures of the online tracker (pnp_track --render): a bird's-eye view of one frame in its ego
// coordinates (x forward = up, y left = left) with the LiDAR points, the ground-truth boxes (thin
// grey), the tracks as boxes coloured by id with their recent history as a trail and their
// forecasts drawn ahead (dots every 0.5 s), and each track's id and score.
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
  explicit TrackHistory(size_t keep = 20) : keep_(keep) {}
  void add(const std::vector<TrackReport>& tracks);  // a frame's tracks; forgets ids that ended
  const std::vector<std::array<double, 2>>& trail(int64_t id) const;

 private:
  size_t keep_;
  std::map<int64_t, std::vector<std::array<double, 2>>> trails_;
};

struct RenderOptions {
  double range_m = 50;  // from the ego to the picture's edge
  int pixels = 800;
};

// points [N, >= 3] ego x, y, z; labels of the frame (ego); to_ego maps world positions (the trails).
Image render_tracking_frame(const Tensor<float>& points, const std::vector<BoxLabel>& labels, const std::vector<TrackReport>& tracks,
                            const TrackHistory& history, const Pose2& to_ego, const std::string& title, const RenderOptions& options);

}  // namespace pnp
