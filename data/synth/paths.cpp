// Geometry on the ground (see world.h): whether two box footprints overlap, and paths (chains of
// straight lines and circular arcs) with their poses, offsets, sub-paths, reversal and distances.
#include <algorithm>
#include <cmath>

#include "autograd/error.h"
#include "data/synth/world.h"
#include "data/synth/world_internal.h"

namespace pnp::synth {

using detail::footprint_radius;
using detail::kInf;
using detail::kPi;
using detail::wrap_angle;

bool footprints_overlap(const Box& a, const Box& b, double margin_m) {
  const double dx = b.x - a.x, dy = b.y - a.y;
  const double reach = footprint_radius(a) + footprint_radius(b) + 3.0 * std::max(margin_m, 0.0);
  if (dx * dx + dy * dy > reach * reach) return false;
  const double ca = std::cos(a.yaw), sa = std::sin(a.yaw), cb = std::cos(b.yaw), sb = std::sin(b.yaw);
  const double a_half_length = 0.5 * a.length + margin_m, a_half_width = 0.5 * a.width + margin_m;
  const double b_half_length = 0.5 * b.length + margin_m, b_half_width = 0.5 * b.width + margin_m;
  const double axes[4][2] = {{ca, sa}, {-sa, ca}, {cb, sb}, {-sb, cb}};
  for (const auto& axis : axes) {  // separating axis test on the four edge normals
    const double ux = axis[0], uy = axis[1];
    const double reach_a = a_half_length * std::abs(ca * ux + sa * uy) + a_half_width * std::abs(-sa * ux + ca * uy);
    const double reach_b = b_half_length * std::abs(cb * ux + sb * uy) + b_half_width * std::abs(-sb * ux + cb * uy);
    if (std::abs(dx * ux + dy * uy) > reach_a + reach_b) return false;
  }
  return true;
}

// ---------------------------------------------------------------------------------------------
// Paths.

Pose2D PathSegment::pose_at(double s) const {
  if (curvature == 0.0) return {x0 + s * std::cos(heading0), y0 + s * std::sin(heading0), heading0};
  const double heading = heading0 + curvature * s;
  return {x0 + (std::sin(heading) - std::sin(heading0)) / curvature, y0 - (std::cos(heading) - std::cos(heading0)) / curvature, heading};
}

double PathSegment::distance_to(double x, double y) const {
  if (curvature == 0.0) {
    const double ux = std::cos(heading0), uy = std::sin(heading0);
    const double along = std::clamp((x - x0) * ux + (y - y0) * uy, 0.0, length);
    return std::hypot(x - (x0 + along * ux), y - (y0 + along * uy));
  }
  const double radius = 1.0 / std::abs(curvature);
  const double cx = x0 - std::sin(heading0) / curvature, cy = y0 + std::cos(heading0) / curvature;
  const double start_angle = std::atan2(y0 - cy, x0 - cx), point_angle = std::atan2(y - cy, x - cx);
  // How far round the arc (in its turning direction) the point's angle lies from the start.
  double swept = curvature > 0 ? point_angle - start_angle : start_angle - point_angle;
  swept = std::fmod(swept, 2.0 * kPi);
  if (swept < 0) swept += 2.0 * kPi;
  if (swept <= std::abs(curvature) * length) return std::abs(std::hypot(x - cx, y - cy) - radius);
  const Pose2D end = pose_at(length);
  return std::min(std::hypot(x - x0, y - y0), std::hypot(x - end.x, y - end.y));
}

Path::Path(const Pose2D& start) : start_(start), end_(start) {}

void Path::add_segment(const PathSegment& segment) {
  if (segments_.empty()) start_ = {segment.x0, segment.y0, segment.heading0};
  segment_start_.push_back(length_);
  segments_.push_back(segment);
  length_ += segment.length;
  end_ = segment.pose_at(segment.length);
}

void Path::add_line(double length_m) { add_segment({end_.x, end_.y, end_.yaw, length_m, 0.0}); }

void Path::add_arc(double radius_m, double angle_rad) {
  add_segment({end_.x, end_.y, end_.yaw, radius_m * std::abs(angle_rad), angle_rad > 0 ? 1.0 / radius_m : -1.0 / radius_m});
}

void Path::append(const Path& other) {
  for (const PathSegment& segment : other.segments_) add_segment(segment);
}

size_t Path::segment_index(double s) const {
  if (segments_.empty()) return 0;
  const auto it = std::upper_bound(segment_start_.begin(), segment_start_.end(), s);
  if (it == segment_start_.begin()) return 0;
  return size_t(it - segment_start_.begin()) - 1;
}

Pose2D Path::pose_at(double s) const {
  if (segments_.empty() || s <= 0.0) {
    return {start_.x + s * std::cos(start_.yaw), start_.y + s * std::sin(start_.yaw), start_.yaw};
  }
  if (s >= length_) {
    const double beyond = s - length_;
    return {end_.x + beyond * std::cos(end_.yaw), end_.y + beyond * std::sin(end_.yaw), end_.yaw};
  }
  const size_t i = segment_index(s);
  return segments_[i].pose_at(s - segment_start_[i]);
}

Path Path::offset(double left_m) const {
  Path out({start_.x - std::sin(start_.yaw) * left_m, start_.y + std::cos(start_.yaw) * left_m, start_.yaw});
  for (const PathSegment& segment : segments_) {
    const double stretch = 1.0 - segment.curvature * left_m;  // arcs get shorter on their inner side
    PNP_CHECK(stretch > 0.05, "Path::offset: offset ", left_m, " m reaches past the centre of an arc of radius ",
              1.0 / std::abs(segment.curvature), " m");
    out.add_segment({segment.x0 - std::sin(segment.heading0) * left_m, segment.y0 + std::cos(segment.heading0) * left_m, segment.heading0,
                     segment.length * stretch, segment.curvature / stretch});
  }
  return out;
}

Path Path::sub_path(double s0, double s1) const {
  Path out(pose_at(s0));
  for (size_t i = 0; i < segments_.size(); ++i) {
    const double a = std::max(s0, segment_start_[i]);
    const double b = std::min(s1, segment_start_[i] + segments_[i].length);
    if (b - a <= 1e-9) continue;
    const Pose2D p = segments_[i].pose_at(a - segment_start_[i]);
    out.add_segment({p.x, p.y, p.yaw, b - a, segments_[i].curvature});
  }
  return out;
}

Path Path::reversed() const {
  Path out({end_.x, end_.y, wrap_angle(end_.yaw + kPi)});
  for (size_t i = segments_.size(); i-- > 0;) {
    const PathSegment& segment = segments_[i];
    const Pose2D e = segment.pose_at(segment.length);
    out.add_segment({e.x, e.y, wrap_angle(e.yaw + kPi), segment.length, -segment.curvature});
  }
  return out;
}

double Path::distance_to(double x, double y) const {
  double best = kInf;
  for (const PathSegment& segment : segments_) best = std::min(best, segment.distance_to(x, y));
  return best;
}

}  // namespace pnp::synth
