// Small helpers of the online loop (pnpnet/online_tracker*.cpp), not part of its interface.
#pragma once

#include <array>
#include <cmath>
#include <utility>
#include <vector>

#include "pnpnet/detection.h"
#include "pnpnet/online_tracker.h"

namespace pnp::detail {

// A loss term of a frame without anything to compare: the scalar 0.
template <class T>
Var<T> zero_loss() {
  return Var<T>(Tensor<T>::scalar(T(0)));
}

// The ego's motion features of a frame: vx, vy (m/s) and its yaw rate w (rad/s) as cos w, sin w.
template <class T>
std::array<T, 4> ego_features(const TrackerFrame& f) {
  return {T(f.ego_vx), T(f.ego_vy), T(std::cos(f.ego_yaw_rate)), T(std::sin(f.ego_yaw_rate))};
}

// The cells whose centres lie within `radius` of (x, y), row-major (at least the cell holding it).
inline std::vector<std::pair<int64_t, int64_t>> cells_within(const DetectionGrid& g, double x, double y, double radius) {
  std::vector<std::pair<int64_t, int64_t>> out;
  const int64_t c0 = std::max<int64_t>(0, int64_t(std::floor((x - radius - g.x_min) / g.cell_x)));
  const int64_t c1 = std::min<int64_t>(g.columns - 1, int64_t(std::floor((x + radius - g.x_min) / g.cell_x)));
  const int64_t r0 = std::max<int64_t>(0, int64_t(std::floor((y - radius - g.y_min) / g.cell_y)));
  const int64_t r1 = std::min<int64_t>(g.rows - 1, int64_t(std::floor((y + radius - g.y_min) / g.cell_y)));
  for (int64_t r = r0; r <= r1; ++r)
    for (int64_t c = c0; c <= c1; ++c)
      if (std::hypot(g.centre_x(c) - x, g.centre_y(r) - y) <= radius) out.push_back({r, c});
  // A radius under half a cell still keeps the cell the point is in.
  const int64_t r = int64_t(std::floor((y - g.y_min) / g.cell_y)), c = int64_t(std::floor((x - g.x_min) / g.cell_x));
  if (out.empty() && r >= 0 && r < g.rows && c >= 0 && c < g.columns) out.push_back({r, c});
  return out;
}

// The least-squares slope of positions p_k at times t_k is sum_k w_k p_k with
// w_k = (t_k - mean t) / sum_j (t_j - mean t)^2 (Note [Forecast on velocity]); all zero when the
// times do not spread (fewer than 2).
inline std::vector<double> slope_weights(const std::vector<double>& seconds) {
  const double n = double(seconds.size());
  double mean = 0, spread = 0;
  for (double s : seconds) mean += s / n;
  for (double s : seconds) spread += (s - mean) * (s - mean);
  std::vector<double> w(seconds.size(), 0.0);
  if (seconds.size() >= 2 && spread > 0)
    for (size_t k = 0; k < seconds.size(); ++k) w[k] = (seconds[k] - mean) / spread;
  return w;
}

}  // namespace pnp::detail
