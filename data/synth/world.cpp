// Generation of the synthetic town and its scenes (see world.h): the road grid with a curved
// ring road, lanes and turns through junctions, sidewalks and crossings, buildings and walls;
// parked cars, a lane-following traffic simulation (intelligent driver model, traffic lights,
// all-way stops, conflict-free junction reservations) and pedestrians walking the sidewalks.
#include "data/synth/world.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "autograd/error.h"

namespace pnp::synth {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kInf = std::numeric_limits<double>::infinity();

double wrap_angle(double a) {  // to [-pi, pi)
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a < 0) a += 2.0 * kPi;
  return a - kPi;
}

// Distance on the ground from (x, y) to the footprint of a box (0 inside it).
double distance_to_footprint(const Box& box, double x, double y) {
  const double c = std::cos(box.yaw), s = std::sin(box.yaw);
  const double dx = x - box.x, dy = y - box.y;
  const double along = c * dx + s * dy, across = -s * dx + c * dy;
  const double ex = std::max(std::abs(along) - 0.5 * box.length, 0.0);
  const double ey = std::max(std::abs(across) - 0.5 * box.width, 0.0);
  return std::hypot(ex, ey);
}

double footprint_radius(const Box& box) { return 0.5 * std::hypot(box.length, box.width); }

}  // namespace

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
  return {x0 + (std::sin(heading) - std::sin(heading0)) / curvature,
          y0 - (std::cos(heading) - std::cos(heading0)) / curvature, heading};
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
    out.add_segment({segment.x0 - std::sin(segment.heading0) * left_m, segment.y0 + std::cos(segment.heading0) * left_m,
                     segment.heading0, segment.length * stretch, segment.curvature / stretch});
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

// ---------------------------------------------------------------------------------------------
// The town.

namespace {

// A uint8 raster on the ground: cell (row, col) covers x in [x0 + col*res, +res) and
// y in [y0 + row*res, +res) (row 0 = smallest y).
struct Raster {
  double x0 = 0, y0 = 0, res = 1;
  int rows = 0, cols = 0;
  std::vector<uint8_t> cells;

  Raster(double min_x, double min_y, double max_x, double max_y, double resolution)
      : x0(min_x), y0(min_y), res(resolution) {
    cols = int(std::ceil((max_x - min_x) / resolution));
    rows = int(std::ceil((max_y - min_y) / resolution));
    cells.assign(size_t(rows) * size_t(cols), 0);
  }

  // Calls paint(row, col, x, y) for the cells whose centres lie in [bx0, bx1] x [by0, by1].
  template <class F>
  void for_cells_in(double bx0, double by0, double bx1, double by1, F&& paint) {
    const int c0 = std::max(0, int(std::floor((bx0 - x0) / res)));
    const int c1 = std::min(cols - 1, int(std::floor((bx1 - x0) / res)));
    const int r0 = std::max(0, int(std::floor((by0 - y0) / res)));
    const int r1 = std::min(rows - 1, int(std::floor((by1 - y0) / res)));
    for (int row = r0; row <= r1; ++row) {
      const double y = y0 + (row + 0.5) * res;
      for (int col = c0; col <= c1; ++col) paint(row, col, x0 + (col + 0.5) * res, y);
    }
  }

  // Sets the cells within half_width of the path.
  void paint_band(const Path& path, double half_width, uint8_t value) {
    for (const PathSegment& segment : path.segments()) {
      double bx0 = kInf, by0 = kInf, bx1 = -kInf, by1 = -kInf;
      const int samples = std::max(2, int(segment.length) + 2);
      for (int k = 0; k < samples; ++k) {
        const Pose2D p = segment.pose_at(segment.length * k / (samples - 1));
        bx0 = std::min(bx0, p.x), by0 = std::min(by0, p.y), bx1 = std::max(bx1, p.x), by1 = std::max(by1, p.y);
      }
      const double pad = half_width + 1.0;
      for_cells_in(bx0 - pad, by0 - pad, bx1 + pad, by1 + pad, [&](int row, int col, double x, double y) {
        if (segment.distance_to(x, y) <= half_width) cells[size_t(row) * size_t(cols) + size_t(col)] = value;
      });
    }
  }

  void paint_box(const Box& box, uint8_t value) {
    const double r = footprint_radius(box);
    for_cells_in(box.x - r, box.y - r, box.x + r, box.y + r, [&](int row, int col, double x, double y) {
      if (distance_to_footprint(box, x, y) == 0.0) cells[size_t(row) * size_t(cols) + size_t(col)] = value;
    });
  }
};

int32_t arm_index(const Junction& junction, int32_t road) {
  for (size_t a = 0; a < junction.arms.size(); ++a) {
    if (junction.arms[a].road == road) return int32_t(a);
  }
  PNP_CHECK(false, "synth::Town: road ", road, " has no arm at junction (", junction.x, ", ", junction.y, ")");
  return -1;
}

int32_t sidewalk_index(int32_t road, int32_t side) { return 2 * road + (side > 0 ? 0 : 1); }

}  // namespace

namespace {

// Where a traffic light is in its cycle: seconds since the green of `arm` began (in [0, cycle)).
double time_in_cycle(const Junction& junction, int32_t arm, double t) {
  const double direction = junction.arms[size_t(arm)].direction;
  const int phase = std::abs(std::cos(direction)) > std::abs(std::sin(direction)) ? 0 : 1;  // along x or along y
  const double cycle = 2.0 * (junction.green_s + junction.all_red_s);
  double tau = std::fmod(t + junction.offset_s - phase * (junction.green_s + junction.all_red_s), cycle);
  if (tau < 0) tau += cycle;
  return tau;
}

}  // namespace

double Junction::green_remaining(int32_t arm, double t) const {
  if (control != JunctionControl::TrafficLight) return 1e9;
  const double tau = time_in_cycle(*this, arm, t);
  return tau < green_s ? green_s - tau : 0.0;
}

double Junction::time_to_green(int32_t arm, double t) const {
  if (control != JunctionControl::TrafficLight) return 0.0;
  const double tau = time_in_cycle(*this, arm, t);
  return tau < green_s ? 0.0 : 2.0 * (green_s + all_red_s) - tau;
}

Town::Town(uint64_t seed, const TownConfig& config) : config_(config) {
  PNP_CHECK(config.roads_per_axis >= 3, "synth::TownConfig: roads_per_axis must be at least 3, got ",
            config.roads_per_axis);
  const double crosswalk_far_edge = sidewalk_offset() + config.crosswalk_width_m;
  PNP_CHECK(config.stop_line_setback_m >= crosswalk_far_edge + 0.5, "synth::TownConfig: stop_line_setback_m (",
            config.stop_line_setback_m, ") must leave room for the crossing, which reaches ", crosswalk_far_edge,
            " m from the junction centre");
  Rng rng(seed);
  Rng road_rng(rng.next_u64());
  Rng control_rng(rng.next_u64());
  Rng building_rng(rng.next_u64());
  build_roads(road_rng);
  build_junction_arms();
  build_lanes();
  build_connectors();
  build_crosswalks_and_conflicts();
  build_sidewalks();
  for (Junction& junction : junctions_) {
    const double u = control_rng.uniform();
    junction.green_s = control_rng.uniform(12.0, 20.0);
    junction.all_red_s = 2.0;
    junction.offset_s = control_rng.uniform(0.0, 2.0 * (junction.green_s + junction.all_red_s));
    if (junction.arms.size() == 3) {
      junction.control = u < config_.priority_road_fraction ? JunctionControl::PriorityRoad : JunctionControl::AllWayStop;
    } else {
      junction.control = u < config_.traffic_light_fraction ? JunctionControl::TrafficLight : JunctionControl::AllWayStop;
    }
    for (JunctionArm& arm : junction.arms) {
      if (junction.control == JunctionControl::AllWayStop) arm.stop_sign = true;
      if (junction.control == JunctionControl::PriorityRoad) {  // the side road: no arm straight opposite
        bool through = false;
        for (const JunctionArm& other : junction.arms) {
          through = through || std::abs(wrap_angle(other.direction - arm.direction - kPi)) < 0.25 * kPi;
        }
        arm.stop_sign = !through;
      }
    }
  }
  build_buildings(building_rng);
  compute_bounds();
  build_surface_raster();
}

void Town::build_roads(Rng& rng) {
  const int n = config_.roads_per_axis;
  const double size = config_.size_m, radius = config_.corner_radius_m;
  grid_x_.assign(size_t(n), 0.0);
  grid_y_.assign(size_t(n), 0.0);
  for (int i = 0; i < n; ++i) {
    grid_x_[size_t(i)] = size * i / (n - 1);
    if (i > 0 && i < n - 1) grid_x_[size_t(i)] += rng.uniform(-config_.road_spacing_jitter_m, config_.road_spacing_jitter_m);
  }
  for (int j = 0; j < n; ++j) {
    grid_y_[size_t(j)] = size * j / (n - 1);
    if (j > 0 && j < n - 1) grid_y_[size_t(j)] += rng.uniform(-config_.road_spacing_jitter_m, config_.road_spacing_jitter_m);
  }
  // A junction wherever two grid roads cross, except at the ring's four corners (rounded off).
  std::vector<int32_t> junction_at(size_t(n * n), -1);
  auto at = [&](int i, int j) { return junction_at[size_t(j * n + i)]; };
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      if ((i == 0 || i == n - 1) && (j == 0 || j == n - 1)) continue;
      junction_at[size_t(j * n + i)] = int32_t(junctions_.size());
      Junction junction;
      junction.x = grid_x_[size_t(i)];
      junction.y = grid_y_[size_t(j)];
      junctions_.push_back(junction);
    }
  }
  struct StraightRoad {
    int32_t from, to;
    bool removable;  // both ends are 4-way junctions inside the ring
    Path centreline;
  };
  auto interior = [&](int i) { return i > 0 && i < n - 1; };
  std::vector<StraightRoad> straight;
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i + 1 < n; ++i) {
      if (at(i, j) < 0 || at(i + 1, j) < 0) continue;
      Path path({grid_x_[size_t(i)], grid_y_[size_t(j)], 0.0});
      path.add_line(grid_x_[size_t(i + 1)] - grid_x_[size_t(i)]);
      straight.push_back({at(i, j), at(i + 1, j), interior(i) && interior(i + 1) && interior(j), path});
    }
  }
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j + 1 < n; ++j) {
      if (at(i, j) < 0 || at(i, j + 1) < 0) continue;
      Path path({grid_x_[size_t(i)], grid_y_[size_t(j)], 0.5 * kPi});
      path.add_line(grid_y_[size_t(j + 1)] - grid_y_[size_t(j)]);
      straight.push_back({at(i, j), at(i, j + 1), interior(j) && interior(j + 1) && interior(i), path});
    }
  }
  // Leave out a few interior pieces; each of their junctions keeps at least three arms.
  std::vector<int> degree(junctions_.size(), 0);
  std::vector<size_t> candidates;
  for (size_t k = 0; k < straight.size(); ++k) {
    ++degree[size_t(straight[k].from)];
    ++degree[size_t(straight[k].to)];
    if (straight[k].removable) candidates.push_back(k);
  }
  std::vector<bool> removed(straight.size(), false);
  int removed_count = 0;
  for (int attempt = 0; attempt < 100 && removed_count < config_.removed_roads && !candidates.empty(); ++attempt) {
    const size_t k = candidates[size_t(rng.randint(0, int64_t(candidates.size())))];
    const size_t a = size_t(straight[k].from), b = size_t(straight[k].to);
    if (removed[k] || degree[a] < 4 || degree[b] < 4) continue;
    removed[k] = true;
    --degree[a];
    --degree[b];
    ++removed_count;
  }
  for (size_t k = 0; k < straight.size(); ++k) {
    if (!removed[k]) roads_.push_back({straight[k].from, straight[k].to, straight[k].centreline});
  }
  // The ring's corners: straight, a quarter circle turning left, straight (counter-clockwise).
  const double min_straight = config_.stop_line_setback_m + 1.0;
  auto corner = [&](int32_t from, int32_t to, Pose2D start, double first, double second) {
    PNP_CHECK(first >= min_straight && second >= min_straight, "synth::TownConfig: corner_radius_m ", radius,
              " leaves no straight road before the ring's first junctions");
    Path path(start);
    path.add_line(first);
    path.add_arc(radius, 0.5 * kPi);
    path.add_line(second);
    roads_.push_back({from, to, path});
  };
  const double x1 = grid_x_[1], xm = grid_x_[size_t(n - 2)], y1 = grid_y_[1], ym = grid_y_[size_t(n - 2)];
  corner(at(n - 2, 0), at(n - 1, 1), {xm, 0.0, 0.0}, size - radius - xm, y1 - radius);
  corner(at(n - 1, n - 2), at(n - 2, n - 1), {size, ym, 0.5 * kPi}, size - radius - ym, size - radius - xm);
  corner(at(1, n - 1), at(0, n - 2), {x1, size, kPi}, x1 - radius, size - radius - ym);
  corner(at(0, 1), at(1, 0), {0.0, y1, -0.5 * kPi}, y1 - radius, x1 - radius);
}

void Town::build_junction_arms() {
  for (size_t r = 0; r < roads_.size(); ++r) {
    JunctionArm start_arm;
    start_arm.road = int32_t(r);
    start_arm.direction = wrap_angle(roads_[r].centreline.start().yaw);
    junctions_[size_t(roads_[r].from_junction)].arms.push_back(start_arm);
    JunctionArm end_arm;
    end_arm.road = int32_t(r);
    end_arm.direction = wrap_angle(roads_[r].centreline.end().yaw + kPi);
    junctions_[size_t(roads_[r].to_junction)].arms.push_back(end_arm);
  }
  auto ccw_key = [](const JunctionArm& arm) { return arm.direction < 0 ? arm.direction + 2.0 * kPi : arm.direction; };
  for (Junction& junction : junctions_) {
    std::sort(junction.arms.begin(), junction.arms.end(),
              [&](const JunctionArm& a, const JunctionArm& b) { return ccw_key(a) < ccw_key(b); });
  }
}

void Town::build_lanes() {  // lane 2r runs along road r's direction, lane 2r+1 against it
  const double setback = config_.stop_line_setback_m;
  for (size_t r = 0; r < roads_.size(); ++r) {
    for (const bool forward : {true, false}) {
      const Road& road = roads_[r];
      const Path right_of_centre = (forward ? road.centreline : road.centreline.reversed()).offset(-0.5 * config_.lane_width_m);
      Lane lane;
      lane.road = int32_t(r);
      lane.from_junction = forward ? road.from_junction : road.to_junction;
      lane.to_junction = forward ? road.to_junction : road.from_junction;
      lane.path = right_of_centre.sub_path(setback, right_of_centre.length() - setback);
      const int32_t id = int32_t(lanes_.size());
      Junction& end_junction = junctions_[size_t(lane.to_junction)];
      lane.arm_at_end = arm_index(end_junction, int32_t(r));
      end_junction.arms[size_t(lane.arm_at_end)].lane_in = id;
      Junction& start_junction = junctions_[size_t(lane.from_junction)];
      start_junction.arms[size_t(arm_index(start_junction, int32_t(r)))].lane_out = id;
      lanes_.push_back(lane);
    }
  }
}

void Town::build_connectors() {
  for (size_t j = 0; j < junctions_.size(); ++j) {
    const Junction& junction = junctions_[j];
    for (const JunctionArm& in : junction.arms) {
      for (const JunctionArm& out : junction.arms) {
        if (&in == &out) continue;
        const double turn_angle = wrap_angle(out.direction - (in.direction + kPi));
        if (std::abs(turn_angle) > 0.75 * kPi) continue;  // no U-turns
        const Pose2D from = lanes_[size_t(in.lane_in)].path.end(), to = lanes_[size_t(out.lane_out)].path.start();
        const double chord = std::hypot(to.x - from.x, to.y - from.y);
        Connector connector;
        connector.junction = int32_t(j);
        connector.from_lane = in.lane_in;
        connector.to_lane = out.lane_out;
        connector.path = Path(from);
        if (std::abs(turn_angle) < 0.25 * kPi) {
          connector.turn = 0;
          connector.path.add_line(chord);
        } else {  // the roads meet at right angles and both lanes end at the stop line: a quarter circle fits
          connector.turn = turn_angle > 0 ? 1 : -1;
          connector.path.add_arc(chord / std::sqrt(2.0), connector.turn * 0.5 * kPi);
        }
        const Pose2D end = connector.path.end();
        PNP_CHECK(std::hypot(end.x - to.x, end.y - to.y) < 0.05, "synth::Town: the turn at junction (", junction.x, ", ",
                  junction.y, ") misses its lane by ", std::hypot(end.x - to.x, end.y - to.y), " m");
        lanes_[size_t(in.lane_in)].connectors.push_back(int32_t(connectors_.size()));
        connectors_.push_back(connector);
      }
    }
  }
}

void Town::build_crosswalks_and_conflicts() {
  const double crosswalk_centre = sidewalk_offset() + 0.5 * config_.crosswalk_width_m;
  for (size_t j = 0; j < junctions_.size(); ++j) {
    Junction& junction = junctions_[j];
    for (size_t a = 0; a < junction.arms.size(); ++a) {
      JunctionArm& arm = junction.arms[a];
      Crosswalk crosswalk;
      crosswalk.junction = int32_t(j);
      crosswalk.arm = int32_t(a);
      crosswalk.area = {junction.x + crosswalk_centre * std::cos(arm.direction),
                        junction.y + crosswalk_centre * std::sin(arm.direction),
                        0.0,
                        arm.direction,
                        2.0 * road_half_width(),
                        config_.crosswalk_width_m,
                        0.0};
      arm.crosswalk = int32_t(crosswalks_.size());
      crosswalks_.push_back(crosswalk);
    }
  }
  // The footprint of a large car (with margin) at every 0.5 m of each connector, from its front at
  // the stop line to its rear leaving the junction.
  const double body_length = 5.6, body_width = 2.5;
  std::vector<std::vector<Box>> bodies(connectors_.size());
  for (size_t c = 0; c < connectors_.size(); ++c) {
    const Path& path = connectors_[c].path;
    const int steps = int(std::ceil((path.length() + body_length) / 0.5));
    for (int k = 0; k <= steps; ++k) {
      const Pose2D p = path.pose_at(-0.5 * body_length + (path.length() + body_length) * k / steps);
      bodies[c].push_back({p.x, p.y, 0.0, p.yaw, body_width, body_length, 0.0});
    }
  }
  std::vector<std::vector<int32_t>> at_junction(junctions_.size());
  for (size_t c = 0; c < connectors_.size(); ++c) at_junction[size_t(connectors_[c].junction)].push_back(int32_t(c));
  for (size_t j = 0; j < junctions_.size(); ++j) {
    const std::vector<int32_t>& here = at_junction[j];
    for (size_t p = 0; p < here.size(); ++p) {
      Connector& first = connectors_[size_t(here[p])];
      for (size_t q = p + 1; q < here.size(); ++q) {
        Connector& second = connectors_[size_t(here[q])];
        bool conflict = first.from_lane == second.from_lane || first.to_lane == second.to_lane;
        for (const Box& a : bodies[size_t(here[p])]) {
          if (conflict) break;
          for (const Box& b : bodies[size_t(here[q])]) {
            if (footprints_overlap(a, b)) {
              conflict = true;
              break;
            }
          }
        }
        if (conflict) {
          first.conflicts.push_back(here[q]);
          second.conflicts.push_back(here[p]);
        }
      }
      for (const JunctionArm& arm : junctions_[j].arms) {
        const Box& area = crosswalks_[size_t(arm.crosswalk)].area;
        for (const Box& body : bodies[size_t(here[p])]) {
          if (footprints_overlap(body, area)) {
            first.crosswalks.push_back(arm.crosswalk);
            break;
          }
        }
      }
    }
  }
}

void Town::build_sidewalks() {  // sidewalk 2r on the left of road r, 2r+1 on its right
  const double offset = sidewalk_offset();
  for (size_t r = 0; r < roads_.size(); ++r) {
    for (const int32_t side : {1, -1}) {
      const Path line = roads_[r].centreline.offset(side * offset);
      Sidewalk sidewalk;
      sidewalk.road = int32_t(r);
      sidewalk.side = side;
      sidewalk.path = line.sub_path(offset, line.length() - offset);  // from corner to corner
      sidewalks_.push_back(sidewalk);
    }
  }
}

bool Town::clear_of_roads(const Box& box, double clearance) const {
  const double radius = footprint_radius(box);
  for (const Road& road : roads_) {
    for (const PathSegment& segment : road.centreline.segments()) {
      if (segment.distance_to(box.x, box.y) > clearance + radius) continue;
      const int samples = int(std::ceil(segment.length / 0.5));
      for (int k = 0; k <= samples; ++k) {
        const Pose2D p = segment.pose_at(segment.length * k / samples);
        if (distance_to_footprint(box, p.x, p.y) < clearance) return false;
      }
    }
  }
  return true;
}

bool Town::try_add_static(const StaticBox& candidate, double clearance_to_buildings) {
  if (!clear_of_roads(candidate.box, road_half_width() + config_.sidewalk_width_m + 0.2)) return false;
  for (const StaticBox& existing : static_boxes_) {
    if (footprints_overlap(candidate.box, existing.box, 0.5 * clearance_to_buildings)) return false;
  }
  static_boxes_.push_back(candidate);
  return true;
}

void Town::place_building_row(Rng& rng, double along_min, double along_max, double frontage, double inward,
                              bool along_x, double max_depth) {
  const double min_size = config_.building_min_size_m;
  if (max_depth < min_size) return;
  double cursor = along_min + rng.uniform(0.0, 3.0);
  while (along_max - cursor >= min_size) {
    const double frontage_length = std::min(rng.uniform(min_size, config_.building_max_size_m), along_max - cursor);
    const double depth = rng.uniform(min_size, max_depth);
    const double setback = rng.uniform(0.0, 2.5);
    const double u = rng.uniform();  // squared: most buildings low, a few tall
    const double height = config_.building_min_height_m + (config_.building_max_height_m - config_.building_min_height_m) * u * u;
    const float intensity = float(rng.uniform(20.0, 60.0));
    const double gap = rng.uniform() < 0.4 ? 0.0 : rng.uniform(1.0, 6.0);
    const bool wall = rng.uniform() < config_.wall_probability;
    const double wall_height = rng.uniform(1.5, 3.0);
    const float wall_intensity = float(rng.uniform(15.0, 45.0));

    const double along = cursor + 0.5 * frontage_length, across = frontage + inward * (setback + 0.5 * depth);
    StaticBox building;
    building.surface = Surface::Building;
    building.intensity = intensity;
    building.box = along_x ? Box{along, across, 0.5 * height, 0.0, depth, frontage_length, height}
                           : Box{across, along, 0.5 * height, 0.0, frontage_length, depth, height};
    try_add_static(building, -0.1);  // neighbours may touch
    if (wall && gap >= 1.5) {        // a wall or fence on the property line, closing the gap
      const double wall_along = cursor + frontage_length + 0.5 * gap, wall_across = frontage + inward * 0.15;
      StaticBox fence;
      fence.surface = Surface::Wall;
      fence.intensity = wall_intensity;
      fence.box = along_x ? Box{wall_along, wall_across, 0.5 * wall_height, 0.0, 0.3, gap, wall_height}
                          : Box{wall_across, wall_along, 0.5 * wall_height, 0.0, gap, 0.3, wall_height};
      try_add_static(fence, -0.1);
    }
    cursor += frontage_length + gap;
  }
}

void Town::build_buildings(Rng& rng) {
  const double block_edge = road_half_width() + config_.sidewalk_width_m + 0.5;  // behind the sidewalk
  const double max_depth = 20.0, row_reach = max_depth + 2.5 + 1.0;  // deepest building + setback + room
  const size_t n = grid_x_.size();
  for (size_t j = 0; j + 1 < n; ++j) {
    for (size_t i = 0; i + 1 < n; ++i) {
      const double x0 = grid_x_[i] + block_edge, x1 = grid_x_[i + 1] - block_edge;
      const double y0 = grid_y_[j] + block_edge, y1 = grid_y_[j + 1] - block_edge;
      const double depth_x_rows = std::min(max_depth, 0.5 * (y1 - y0) - 3.5);
      const double depth_y_rows = std::min(max_depth, 0.5 * (x1 - x0) - 3.5);
      place_building_row(rng, x0, x1, y0, 1.0, true, depth_x_rows);   // along the road below the block
      place_building_row(rng, x0, x1, y1, -1.0, true, depth_x_rows);  // above
      place_building_row(rng, y0 + row_reach, y1 - row_reach, x0, 1.0, false, depth_y_rows);  // left
      place_building_row(rng, y0 + row_reach, y1 - row_reach, x1, -1.0, false, depth_y_rows); // right
      for (int attempt = 0; attempt < 3; ++attempt) {  // something in the courtyard
        const double length = rng.uniform(10.0, 30.0), width = rng.uniform(10.0, 30.0);
        const double x = rng.uniform(x0, x1), y = rng.uniform(y0, y1);
        const double u = rng.uniform();
        const double height = config_.building_min_height_m + (config_.building_max_height_m - config_.building_min_height_m) * u;
        StaticBox building;
        building.surface = Surface::Building;
        building.intensity = float(rng.uniform(20.0, 60.0));
        building.box = {x, y, 0.5 * height, 0.0, width, length, height};
        if (x - 0.5 * length < x0 || x + 0.5 * length > x1 || y - 0.5 * width < y0 || y + 0.5 * width > y1) continue;
        try_add_static(building, 3.0);
      }
    }
  }
  // The built-up band outside the ring road, facing it.
  const double lo = -block_edge, hi = config_.size_m + block_edge, band = config_.outer_band_m;
  place_building_row(rng, lo - band, hi + band, lo, -1.0, true, band - 5.0);
  place_building_row(rng, lo - band, hi + band, hi, 1.0, true, band - 5.0);
  place_building_row(rng, lo, hi, lo, -1.0, false, band - 5.0);
  place_building_row(rng, lo, hi, hi, 1.0, false, band - 5.0);
}

void Town::compute_bounds() {
  min_x_ = min_y_ = kInf;
  max_x_ = max_y_ = -kInf;
  auto include = [&](double x, double y, double pad) {
    min_x_ = std::min(min_x_, x - pad), min_y_ = std::min(min_y_, y - pad);
    max_x_ = std::max(max_x_, x + pad), max_y_ = std::max(max_y_, y + pad);
  };
  const double road_pad = road_half_width() + config_.sidewalk_width_m;
  for (const Road& road : roads_) {
    for (double s = 0; s < road.centreline.length(); s += 1.0) {
      const Pose2D p = road.centreline.pose_at(s);
      include(p.x, p.y, road_pad);
    }
    include(road.centreline.end().x, road.centreline.end().y, road_pad);
  }
  for (const StaticBox& b : static_boxes_) include(b.box.x, b.box.y, footprint_radius(b.box));
}

void Town::build_surface_raster() {
  Raster raster(min_x_ - 5.0, min_y_ - 5.0, max_x_ + 5.0, max_y_ + 5.0, surface_res_);
  const double half = road_half_width();
  for (const Road& road : roads_) raster.paint_band(road.centreline, half + config_.sidewalk_width_m, uint8_t(Surface::Sidewalk));
  for (const Road& road : roads_) raster.paint_band(road.centreline, half, uint8_t(Surface::Road));
  for (const Crosswalk& crosswalk : crosswalks_) raster.paint_box(crosswalk.area, uint8_t(Surface::Crosswalk));
  surface_x0_ = raster.x0;
  surface_y0_ = raster.y0;
  surface_rows_ = raster.rows;
  surface_cols_ = raster.cols;
  surface_ = std::move(raster.cells);
}

std::vector<uint8_t> Town::drivable_mask(double resolution_m, int& rows, int& cols, double& origin_x,
                                         double& origin_y) const {
  PNP_CHECK(resolution_m > 0.0, "synth::Town::drivable_mask: resolution must be positive, got ", resolution_m);
  origin_x = std::floor(min_x_);
  origin_y = std::floor(min_y_);
  Raster raster(origin_x, origin_y, std::ceil(max_x_), std::ceil(max_y_), resolution_m);
  for (const Road& road : roads_) raster.paint_band(road.centreline, road_half_width(), 255);
  rows = raster.rows;
  cols = raster.cols;
  std::vector<uint8_t> image(raster.cells.size());
  for (int row = 0; row < rows; ++row) {  // flip: image row 0 is the largest y
    std::copy_n(raster.cells.begin() + std::ptrdiff_t(row) * cols, cols,
                image.begin() + std::ptrdiff_t(rows - 1 - row) * cols);
  }
  return image;
}

bool Town::is_drivable(double x, double y) const {
  for (const Road& road : roads_) {
    if (road.centreline.distance_to(x, y) <= road_half_width()) return true;
  }
  return false;
}

Surface Town::ground_surface(double x, double y) const {
  const int col = int(std::floor((x - surface_x0_) / surface_res_));
  const int row = int(std::floor((y - surface_y0_) / surface_res_));
  if (col < 0 || row < 0 || col >= surface_cols_ || row >= surface_rows_) return Surface::Ground;
  return Surface(surface_[size_t(row) * size_t(surface_cols_) + size_t(col)]);
}

void Town::bounds(double& min_x, double& min_y, double& max_x, double& max_y) const {
  min_x = min_x_;
  min_y = min_y_;
  max_x = max_x_;
  max_y = max_y_;
}

// ---------------------------------------------------------------------------------------------
// Scenes.

namespace {

// Car following: the intelligent driver model (Treiber, Hennecke and Helbing, 2000).
constexpr double kMaxAccel = 2.0;        // m/s^2
constexpr double kComfortDecel = 2.0;    // m/s^2
constexpr double kTimeHeadway = 1.2;     // s
constexpr double kMinGap = 2.0;          // m, bumper to bumper when standing
constexpr double kEmergencyDecel = 8.0;  // m/s^2
constexpr double kLateralAccel = 2.0;    // m/s^2 through curves: v <= sqrt(a / curvature)
constexpr double kCurveDecel = 1.5;      // m/s^2 when slowing down for a curve ahead
constexpr double kLookahead = 80.0;      // m, how far ahead a car looks for the car in front
// A car asks to enter the next junction (and, while it may not, brakes for the stop line) from
// where it could still stop at kApproachDecel, plus kApproachDistance.
constexpr double kApproachDecel = 1.5;     // m/s^2
constexpr double kApproachDistance = 6.0;  // m
constexpr double kStopLineGap = 0.5;       // m, front bumper to the stop line when waiting there
constexpr double kDilemmaDecel = 4.0;      // m/s^2: a car that could not stop at this drives on through yellow
constexpr double kSiblingReach = 15.0;     // m: a car on another turn from our lane is in front of us this far in
constexpr double kQueueGap = 4.0;          // m beyond its length a car needs on the lane after a junction
constexpr double kEgoMinDistance = 100.0;  // m the ego should drive during a scene
constexpr double kStoppedSpeed = 0.3;      // m/s: slower counts as "vehicle.stopped"
constexpr double kStandingSpeed = 0.2;     // m/s: slower counts as "pedestrian.standing"
constexpr double kWalkAccel = 1.0;         // m/s^2, pedestrians starting and stopping
constexpr double kCrossProbability = 0.15;  // that a pedestrian reaching a junction crosses the road there

void sample_car_size(Rng& rng, double& width, double& length, double& height) {
  length = rng.uniform(4.2, 5.2);
  width = rng.uniform(1.7, 2.1);
  height = rng.uniform(1.4, 1.9);
}

// A car of the traffic simulation.
struct SimCar {
  Path path;                        // the whole route, lanes and connectors end to end
  std::vector<int32_t> pieces;      // route: lane ids at even indices, connector ids at odd ones
  std::vector<double> piece_start;  // arc length where each piece starts; one more entry: the route length
  std::vector<int32_t> turns;       // per piece: the connector's turn (0 for lanes)
  double width = 1.9, length = 4.6, height = 1.6;
  double desired_speed = 10.0, stop_dwell_s = 1.5;
  double s = 0, v = 0;              // arc length of the body centre along path (m), speed (m/s)
  size_t piece = 0;                 // route index of the piece under the centre
  size_t segment = 0;               // path segment under the centre
  int64_t granted = -1;             // route index of the last connector the car may drive into
  bool stopped_at_line = false;     // all-way stops: came to rest at the stop line ...
  double stopped_since = 0;         //   ... at this time
  bool requesting = false;          // asked for the junction ...
  double request_since = 0;         //   ... since this time (first come, first served)
  std::vector<double> s_samples, v_samples;  // recorded from t = 0
};

SimCar make_route(const Town& town, int32_t first_lane, double min_length, Rng& rng) {
  SimCar car;
  car.pieces.push_back(first_lane);
  car.path = Path(town.lanes()[size_t(first_lane)].path.start());
  car.path.append(town.lanes()[size_t(first_lane)].path);
  car.piece_start = {0.0, car.path.length()};
  car.turns = {0};
  while (car.path.length() < min_length) {
    const Lane& lane = town.lanes()[size_t(car.pieces.back())];
    double total_weight = 0;
    for (const int32_t c : lane.connectors) total_weight += town.connectors()[size_t(c)].turn == 0 ? 2.0 : 1.0;
    double pick = rng.uniform(0.0, total_weight);
    int32_t chosen = lane.connectors.back();
    for (const int32_t c : lane.connectors) {
      pick -= town.connectors()[size_t(c)].turn == 0 ? 2.0 : 1.0;
      if (pick < 0) {
        chosen = c;
        break;
      }
    }
    const Connector& connector = town.connectors()[size_t(chosen)];
    car.pieces.push_back(chosen);
    car.turns.push_back(connector.turn);
    car.path.append(connector.path);
    car.piece_start.push_back(car.path.length());
    car.pieces.push_back(connector.to_lane);
    car.turns.push_back(0);
    car.path.append(town.lanes()[size_t(connector.to_lane)].path);
    car.piece_start.push_back(car.path.length());
  }
  return car;
}

double idm_acceleration(double v, double desired_speed, double gap, double closing_speed) {
  const double free_road = 1.0 - std::pow(v / std::max(desired_speed, 0.5), 4);
  if (!(gap < kInf)) return kMaxAccel * free_road;
  if (gap <= 0.05) return -kEmergencyDecel;
  const double wanted_gap =
      kMinGap + std::max(0.0, v * kTimeHeadway + v * closing_speed / (2.0 * std::sqrt(kMaxAccel * kComfortDecel)));
  return kMaxAccel * (free_road - (wanted_gap / gap) * (wanted_gap / gap));
}

struct TimeInterval {
  double begin = 0, end = 0;
};

// Lane-following traffic. Each step: find the car in front (along each car's own route, over
// the lanes and connectors it will drive); let the cars approaching a stop line into their
// junction, first come first served (side roads after the through road), when the light is green
// or they have stood at their stop sign long enough, no car is in or let into a conflicting
// connector, no pedestrian will be on the crossings they drive over before they are through, and
// the lane after the junction has room; then move every car by the intelligent driver model,
// never past the car in front or a stop line it may not cross.
class TrafficSimulation {
 public:
  TrafficSimulation(const Town& town, std::vector<SimCar>& cars, const std::vector<std::vector<TimeInterval>>& crossing_busy)
      : town_(town), cars_(cars), crossing_busy_(crossing_busy), lane_count_(town.lanes().size()) {
    registry_.resize(town.lanes().size() + town.connectors().size());
    connector_users_.resize(town.connectors().size());
    lane_reserved_.resize(town.lanes().size());
    leader_gap_.resize(cars.size());
    leader_speed_.resize(cars.size());
    leader_rear_.resize(cars.size());
    leader_.resize(cars.size());
  }

  void step(double t, double dt) {
    for (SimCar& car : cars_) {
      while (car.piece + 2 < car.piece_start.size() && car.s >= car.piece_start[car.piece + 1]) ++car.piece;
      const std::vector<double>& starts = car.path.segment_starts();
      while (car.segment + 1 < starts.size() && car.s >= starts[car.segment + 1]) ++car.segment;
    }
    register_bodies();
    find_leaders();
    grant_junctions(t);
    move(dt);
  }

 private:
  struct Occupant {
    int32_t car;
    size_t route_index;
  };

  size_t registry_index(const SimCar& car, size_t k) const {
    return k % 2 == 0 ? size_t(car.pieces[k]) : lane_count_ + size_t(car.pieces[k]);
  }
  static size_t next_connector(const SimCar& car) { return car.piece % 2 == 0 ? car.piece + 1 : car.piece + 2; }
  static bool must_stop(const SimCar& car) {
    const size_t k = next_connector(car);
    return k + 1 >= car.pieces.size() || int64_t(k) > car.granted;
  }
  static double approach_distance(double v) { return v * v / (2.0 * kApproachDecel) + kApproachDistance; }
  static double stop_position(const SimCar& car) {
    const size_t k = next_connector(car);
    return k + 1 >= car.pieces.size() ? car.piece_start.back() : car.piece_start[k];
  }

  // Lists every car under each lane and connector its body (with 0.5 m margin) touches, and
  // counts the cars inside or let into each connector.
  void register_bodies() {
    for (auto& list : registry_) list.clear();
    std::fill(connector_users_.begin(), connector_users_.end(), 0);
    std::fill(lane_reserved_.begin(), lane_reserved_.end(), 0.0);
    for (size_t i = 0; i < cars_.size(); ++i) {
      const SimCar& car = cars_[i];
      const double rear = car.s - 0.5 * car.length - 0.5, front = car.s + 0.5 * car.length + 0.5;
      for (size_t k = car.piece + 1; k-- > 0;) {
        if (car.piece_start[k + 1] <= rear) break;
        registry_[registry_index(car, k)].push_back({int32_t(i), k});
      }
      for (size_t k = car.piece + 1; k + 1 < car.piece_start.size() && car.piece_start[k] < front; ++k) {
        registry_[registry_index(car, k)].push_back({int32_t(i), k});
      }
      for (const int64_t k : {car.granted, car.granted - 2}) {
        if (k < 1 || k % 2 == 0 || size_t(k) + 1 >= car.pieces.size()) continue;
        if (car.s - 0.5 * car.length < car.piece_start[size_t(k) + 1]) {
          ++connector_users_[size_t(car.pieces[size_t(k)])];
          lane_reserved_[size_t(car.pieces[size_t(k) + 1])] += car.length + kQueueGap;
        }
      }
    }
  }

  // The nearest rear bumper ahead of each car along its route: gap to it, its position in the
  // car's own arc length and its speed.
  void find_leaders() {
    for (size_t i = 0; i < cars_.size(); ++i) {
      const SimCar& car = cars_[i];
      const double front = car.s + 0.5 * car.length;
      double best_gap = kInf, best_rear = kInf, best_speed = 0;
      int32_t best_car = -1;
      for (size_t k = car.piece; k + 1 < car.piece_start.size(); ++k) {
        const double piece_begin = car.piece_start[k], piece_length = car.piece_start[k + 1] - piece_begin;
        if (piece_begin - front > std::min(kLookahead, best_gap)) break;
        // Cars on this piece, and on the first metres of the other turns from the same lane
        // (they start where this one does, so a car there is in front of us until it has turned away).
        auto consider = [&](size_t registry, double reach) {
          for (const Occupant& other : registry_[registry]) {
            if (size_t(other.car) == i) continue;
            const SimCar& o = cars_[size_t(other.car)];
            const double rear_on_piece = (o.s - 0.5 * o.length) - o.piece_start[other.route_index];
            if (rear_on_piece > reach) continue;  // its rear is on a later piece (or has turned away)
            const double rear = piece_begin + std::max(0.0, rear_on_piece);
            if (rear <= car.s) continue;  // behind us
            if (rear - front < best_gap) {
              best_gap = rear - front;
              best_rear = rear;
              best_speed = o.v;
              best_car = other.car;
            }
          }
        };
        consider(registry_index(car, k), piece_length);
        if (k % 2 == 1) {
          const Connector& connector = town_.connectors()[size_t(car.pieces[k])];
          for (const int32_t sibling : town_.lanes()[size_t(connector.from_lane)].connectors) {
            if (sibling != car.pieces[k]) consider(lane_count_ + size_t(sibling), kSiblingReach);
          }
        }
      }
      leader_gap_[i] = best_gap;
      leader_rear_[i] = best_rear;
      leader_speed_[i] = best_speed;
      leader_[i] = best_car;
    }
  }

  // True when the car in front of car i, still before the stop line, may drive into the same
  // connector: car i can follow it through (a platoon on green).
  bool follows_through(size_t i, int32_t connector) const {
    if (leader_[i] < 0) return false;
    const SimCar& leader = cars_[size_t(leader_[i])];
    if (leader.piece % 2 == 1 && leader.pieces[leader.piece] == connector) return true;  // already in it
    const size_t k = next_connector(leader);
    return !must_stop(leader) && k < leader.pieces.size() && leader.pieces[k] == connector;
  }

  bool crossings_clear(const Connector& connector, double begin, double end) const {
    for (const int32_t crosswalk : connector.crosswalks) {
      for (const TimeInterval& busy : crossing_busy_[size_t(crosswalk)]) {
        if (busy.begin < end && busy.end > begin) return false;
      }
    }
    return true;
  }

  double room_on_lane(int32_t lane) const {
    double room = town_.lanes()[size_t(lane)].path.length();
    for (const Occupant& other : registry_[size_t(lane)]) {
      const SimCar& o = cars_[size_t(other.car)];
      room = std::min(room, std::max(0.0, (o.s - 0.5 * o.length) - o.piece_start[other.route_index]));
    }
    return room - lane_reserved_[size_t(lane)];
  }

  void grant_junctions(double t) {
    struct Request {
      size_t car;
      size_t route_index;
      double since;
      bool gives_way;
    };
    std::vector<Request> requests;
    for (size_t i = 0; i < cars_.size(); ++i) {
      SimCar& car = cars_[i];
      const size_t k = next_connector(car);
      if (!must_stop(car) || k + 1 >= car.pieces.size()) continue;
      const double front = car.s + 0.5 * car.length, distance = car.piece_start[k] - front;
      if (distance < 3.0 && car.v < 0.3 && !car.stopped_at_line) {
        car.stopped_at_line = true;
        car.stopped_since = t;
      }
      if (distance > approach_distance(car.v)) continue;
      const Connector& connector = town_.connectors()[size_t(car.pieces[k])];
      if (leader_rear_[i] < car.piece_start[k] && !follows_through(i, car.pieces[k])) continue;  // waits its turn
      const Junction& junction = town_.junctions()[size_t(connector.junction)];
      const int32_t arm = town_.lanes()[size_t(connector.from_lane)].arm_at_end;
      const bool stop_sign = junction.arms[size_t(arm)].stop_sign;
      if (junction.control == JunctionControl::TrafficLight) {
        const double time_to_line = distance / std::max(car.v, 1.0);
        const bool can_stop = car.v * car.v / (2.0 * kDilemmaDecel) < distance - 0.5;
        if (can_stop && junction.green_remaining(arm, t) < time_to_line + 1.0) continue;
      } else if (stop_sign && (!car.stopped_at_line || t - car.stopped_since < car.stop_dwell_s)) {
        continue;
      }
      if (!car.requesting) {
        car.requesting = true;
        car.request_since = t;
      }
      requests.push_back({i, k, car.request_since, stop_sign});
    }
    // First come, first served, but a side road behind a stop sign gives way to the through road.
    std::sort(requests.begin(), requests.end(), [](const Request& a, const Request& b) {
      if (a.gives_way != b.gives_way) return b.gives_way;
      return a.since != b.since ? a.since < b.since : a.car < b.car;
    });
    std::vector<int32_t> waiting;  // connectors of earlier requests that had to wait
    for (const Request& request : requests) {
      SimCar& car = cars_[request.car];
      const int32_t id = car.pieces[request.route_index];
      const Connector& connector = town_.connectors()[size_t(id)];
      bool free = true;
      for (const int32_t other : connector.conflicts) {
        if (town_.connectors()[size_t(other)].from_lane == connector.from_lane) continue;  // followed, see find_leaders
        if (connector_users_[size_t(other)] > 0 || std::find(waiting.begin(), waiting.end(), other) != waiting.end()) {
          free = false;
          break;
        }
      }
      if (free) {  // time to drive from here to where the rear has left the junction, with margin
        const double distance = car.piece_start[request.route_index + 1] + 0.5 * car.length + 3.0 - car.s;
        const double curvature = std::abs(connector.path.segments().front().curvature);
        const double turn_speed = curvature > 0.0 ? std::sqrt(kLateralAccel / curvature) : car.desired_speed;
        const double speed = std::min(std::max(car.v, std::sqrt(kMaxAccel * distance / 2.0)), turn_speed);
        const double clear_time = distance / std::max(speed, 1.0) + 2.5;
        free = crossings_clear(connector, t, t + clear_time) &&
               room_on_lane(connector.to_lane) >= car.length + kQueueGap;
      }
      if (!free) {
        waiting.push_back(id);
        continue;
      }
      car.granted = int64_t(request.route_index);
      car.requesting = false;
      car.stopped_at_line = false;
      ++connector_users_[size_t(id)];
      lane_reserved_[size_t(connector.to_lane)] += car.length + kQueueGap;
    }
  }

  // Desired speed: the car's own, lowered ahead of curves so it can take them at kLateralAccel.
  static double curve_limited_speed(const SimCar& car) {
    double speed = car.desired_speed;
    const std::vector<PathSegment>& segments = car.path.segments();
    const std::vector<double>& starts = car.path.segment_starts();
    for (size_t j = car.segment; j < segments.size(); ++j) {
      const double ahead = starts[j] - car.s;
      if (ahead > 60.0) break;
      const double curvature = std::abs(segments[j].curvature);
      if (curvature < 1e-4) continue;
      const double curve_speed = std::sqrt(kLateralAccel / curvature);
      speed = std::min(speed, std::sqrt(curve_speed * curve_speed + 2.0 * kCurveDecel * std::max(0.0, ahead)));
    }
    return speed;
  }

  void move(double dt) {
    std::vector<double> new_s(cars_.size()), new_v(cars_.size());
    for (size_t i = 0; i < cars_.size(); ++i) {
      const SimCar& car = cars_[i];
      const double front = car.s + 0.5 * car.length;
      const double desired = curve_limited_speed(car);
      double accel = idm_acceleration(car.v, desired, leader_gap_[i], car.v - leader_speed_[i]);
      double limit = leader_rear_[i] < kInf ? leader_rear_[i] - 0.3 - front : kInf;
      const double line = stop_position(car);
      if (must_stop(car) && line - front <= approach_distance(car.v)) {
        accel = std::min(accel, idm_acceleration(car.v, desired, line - kStopLineGap + kMinGap - front, car.v));
        limit = std::min(limit, line - 0.05 - front);
      }
      accel = std::max(accel, -kEmergencyDecel);
      double v = std::max(0.0, car.v + accel * dt);
      double displacement = 0.5 * (car.v + v) * dt;  // trapezoid, so that the Hermite samples stay monotone
      if (displacement > limit) {
        displacement = std::max(0.0, limit);
        v = std::clamp(2.0 * displacement / dt - car.v, 0.0, v);
      }
      new_s[i] = car.s + displacement;
      new_v[i] = v;
    }
    for (size_t i = 0; i < cars_.size(); ++i) {
      cars_[i].s = new_s[i];
      cars_[i].v = new_v[i];
    }
  }

  const Town& town_;
  std::vector<SimCar>& cars_;
  const std::vector<std::vector<TimeInterval>>& crossing_busy_;
  size_t lane_count_;
  std::vector<std::vector<Occupant>> registry_;  // per lane, then per connector
  std::vector<int32_t> connector_users_;
  std::vector<double> lane_reserved_;            // room promised to cars still in a connector
  std::vector<double> leader_gap_, leader_speed_, leader_rear_;
  std::vector<int32_t> leader_;  // the car in front, or -1
};

// Parked cars along the road edges, in the parking strips, clear of junctions and crossings.
std::vector<Box> place_parked_cars(const Town& town, double occupancy, Rng& rng) {
  const TownConfig& config = town.config();
  const double strip_offset = config.lane_width_m + 0.5 * config.parking_width_m;
  const double margin = config.stop_line_setback_m + 2.5;
  std::vector<Box> parked;
  for (const Road& road : town.roads()) {
    for (const int side : {-1, 1}) {
      const Path strip = road.centreline.offset(side * strip_offset);
      const double end = strip.length() - margin;
      double s = margin + rng.uniform(0.0, 3.0);
      while (true) {
        double width = 0, length = 0, height = 0;
        sample_car_size(rng, width, length, height);
        const bool occupied = rng.uniform() < occupancy;
        const double yaw_noise = rng.normal(0.0, 0.02);
        const double gap = rng.uniform(0.8, 2.5), empty_slot = rng.uniform(5.5, 7.0);
        if (s + length > end) break;
        if (!occupied) {
          s += empty_slot;
          continue;
        }
        const Pose2D p = strip.pose_at(s + 0.5 * length);
        // Cars face the traffic of their side: along the road on its right, against it on its left.
        const double yaw = wrap_angle(p.yaw + (side > 0 ? kPi : 0.0) + yaw_noise);
        parked.push_back({p.x, p.y, 0.5 * height, yaw, width, length, height});
        s += length + gap;
      }
    }
  }
  return parked;
}

// ---- pedestrians

struct WalkPlan {
  std::vector<std::array<double, 2>> points;  // on the sidewalks' walking lines and over crossings
  std::vector<double> waits;                  // seconds to stand at each point
  std::vector<int32_t> crossings;             // the crosswalk walked over on the leg starting at each point, or -1
  double length = 0;
};

void add_point(WalkPlan& plan, double x, double y) {
  if (!plan.points.empty()) {
    const double step = std::hypot(x - plan.points.back()[0], y - plan.points.back()[1]);
    if (step < 0.05) return;
    plan.length += step;
  }
  plan.points.push_back({x, y});
  plan.waits.push_back(0.0);
  plan.crossings.push_back(-1);
}

// Points along a sidewalk from arc length s_from (excluded) to s_to, arcs sampled every 2 m.
void add_sidewalk_points(WalkPlan& plan, const Path& path, double s_from, double s_to) {
  const double lo = std::min(s_from, s_to), hi = std::max(s_from, s_to);
  std::vector<double> marks;
  const std::vector<PathSegment>& segments = path.segments();
  for (size_t j = 0; j < segments.size(); ++j) {
    const double a = path.segment_starts()[j], b = a + segments[j].length;
    if (b <= lo || a >= hi) continue;
    if (a > lo) marks.push_back(a);
    if (segments[j].curvature != 0.0) {
      const int pieces = int(std::ceil(segments[j].length / 2.0));
      for (int m = 1; m < pieces; ++m) {
        const double s = a + segments[j].length * m / pieces;
        if (s > lo && s < hi) marks.push_back(s);
      }
    }
  }
  std::sort(marks.begin(), marks.end());
  if (s_to < s_from) std::reverse(marks.begin(), marks.end());
  marks.push_back(s_to);
  for (const double s : marks) {
    const Pose2D p = path.pose_at(s);
    add_point(plan, p.x, p.y);
  }
}

// A random walk over the sidewalks from (sidewalk, s, direction), going round corners and over
// crossings, at least min_length long.
WalkPlan plan_walk(const Town& town, int32_t sidewalk, double s, int direction, double min_length, Rng& rng) {
  const double curb_inset = 0.5 * town.config().crosswalk_width_m;  // crossing centre, from the sidewalk's end
  WalkPlan plan;
  {
    const Pose2D p = town.sidewalks()[size_t(sidewalk)].path.pose_at(s);
    add_point(plan, p.x, p.y);
  }
  bool no_crossing_next = false;
  for (int leg = 0; leg < 40 && plan.length < min_length; ++leg) {
    const Sidewalk& walk = town.sidewalks()[size_t(sidewalk)];
    const Road& road = town.roads()[size_t(walk.road)];
    const int32_t junction_id = direction > 0 ? road.to_junction : road.from_junction;
    const Junction& junction = town.junctions()[size_t(junction_id)];
    const int32_t arm = arm_index(junction, walk.road);
    const int32_t arms = int32_t(junction.arms.size());
    const int side = direction > 0 ? -walk.side : walk.side;  // +1: left of the arm, looking out of the junction
    const double end = direction > 0 ? walk.path.length() : 0.0;
    const double curb = end - direction * curb_inset;
    const bool cross = !no_crossing_next && rng.uniform() < kCrossProbability && (curb - s) * direction > 0.0;
    const double wait = rng.uniform() < 0.5 ? rng.uniform(0.5, 6.0) : 0.0;
    const bool walk_back = rng.uniform() < 0.5;
    no_crossing_next = false;
    if (cross) {  // over the road this sidewalk runs along, then on along the other side
      add_sidewalk_points(plan, walk.path, s, curb);
      plan.waits.back() = wait;
      plan.crossings.back() = junction.arms[size_t(arm)].crosswalk;
      const int32_t other = sidewalk_index(walk.road, -walk.side);
      const Path& other_path = town.sidewalks()[size_t(other)].path;
      const double other_s = direction > 0 ? other_path.length() - curb_inset : curb_inset;
      const Pose2D p = other_path.pose_at(other_s);
      add_point(plan, p.x, p.y);
      sidewalk = other;
      s = other_s;
      if (walk_back) {
        direction = -direction;
      } else {
        no_crossing_next = true;
      }
    } else {  // round the corner onto the neighbouring arm's sidewalk (or straight on at a T-junction)
      add_sidewalk_points(plan, walk.path, s, end);
      const JunctionArm& next_arm = junction.arms[size_t((arm + side + arms) % arms)];
      const bool starts_here = town.roads()[size_t(next_arm.road)].from_junction == junction_id;
      const int next_side = starts_here ? -side : side;
      sidewalk = sidewalk_index(next_arm.road, next_side);
      direction = starts_here ? 1 : -1;
      s = starts_here ? 0.0 : town.sidewalks()[size_t(sidewalk)].path.length();
      const Pose2D p = town.sidewalks()[size_t(sidewalk)].path.pose_at(s);
      add_point(plan, p.x, p.y);
    }
    const double remaining = direction > 0 ? town.sidewalks()[size_t(sidewalk)].path.length() - s : s;
    if (plan.length + remaining >= min_length) {  // the rest fits on this sidewalk
      const double target = s + direction * std::min(remaining, min_length - plan.length + 1.0);
      add_sidewalk_points(plan, town.sidewalks()[size_t(sidewalk)].path, s, target);
      break;
    }
  }
  return plan;
}

// The polyline moved right_m to the right of the walking direction (mitred corners).
std::vector<std::array<double, 2>> offset_to_right(const std::vector<std::array<double, 2>>& points, double right_m) {
  const size_t n = points.size();
  std::vector<std::array<double, 2>> out(n);
  auto right_normal = [&](size_t a, size_t b) {
    const double dx = points[b][0] - points[a][0], dy = points[b][1] - points[a][1], len = std::hypot(dx, dy);
    return std::array<double, 2>{dy / len, -dx / len};
  };
  for (size_t i = 0; i < n; ++i) {
    std::array<double, 2> normal;
    if (i == 0) {
      normal = right_normal(0, 1);
    } else if (i + 1 == n) {
      normal = right_normal(n - 2, n - 1);
    } else {
      const std::array<double, 2> in = right_normal(i - 1, i), out_normal = right_normal(i, i + 1);
      const double dot = in[0] * out_normal[0] + in[1] * out_normal[1];
      normal = dot > -0.9 ? std::array<double, 2>{(in[0] + out_normal[0]) / (1.0 + dot), (in[1] + out_normal[1]) / (1.0 + dot)}
                          : in;
    }
    out[i] = {points[i][0] + right_m * normal[0], points[i][1] + right_m * normal[1]};
  }
  return out;
}

// A path through the points with the corners rounded (radius up to radius_m, less on short
// legs); vertex_s[i] is the arc length next to point i (mid-corner).
Path rounded_path(const std::vector<std::array<double, 2>>& points, double radius_m, std::vector<double>& vertex_s) {
  const size_t n = points.size();
  std::vector<double> leg_length(n - 1), leg_heading(n - 1);
  for (size_t i = 0; i + 1 < n; ++i) {
    const double dx = points[i + 1][0] - points[i][0], dy = points[i + 1][1] - points[i][1];
    leg_length[i] = std::hypot(dx, dy);
    leg_heading[i] = std::atan2(dy, dx);
  }
  std::vector<double> turn(n, 0.0), tangent(n, 0.0), radius(n, 0.0);
  for (size_t i = 1; i + 1 < n; ++i) {
    turn[i] = wrap_angle(leg_heading[i] - leg_heading[i - 1]);
    if (std::abs(turn[i]) < 1e-3) continue;
    const double half_tan = std::tan(0.5 * std::abs(turn[i]));
    tangent[i] = std::min(radius_m * half_tan, 0.45 * std::min(leg_length[i - 1], leg_length[i]));
    radius[i] = tangent[i] / half_tan;
  }
  Path path({points[0][0], points[0][1], leg_heading[0]});
  vertex_s.assign(n, 0.0);
  for (size_t i = 0; i + 1 < n; ++i) {
    path.add_line(std::max(0.0, leg_length[i] - tangent[i] - tangent[i + 1]));
    if (i + 2 < n) {
      if (tangent[i + 1] > 0.0) {
        const double before = path.length();
        path.add_arc(radius[i + 1], turn[i + 1]);
        vertex_s[i + 1] = 0.5 * (before + path.length());
      } else {
        vertex_s[i + 1] = path.length();
      }
    }
  }
  vertex_s[n - 1] = path.length();
  return path;
}

struct Stop {
  double s = 0, duration = 0;
  // At a crossing with traffic lights: wait after `duration` until the cars crossed have red long
  // enough to walk over (crossing_time seconds).
  const Junction* junction = nullptr;
  int32_t arm = -1;
  double crossing_time = 0;

  bool may_go(double t) const {
    if (junction == nullptr || junction->control != JunctionControl::TrafficLight) return true;
    return junction->green_remaining(arm, t) <= 0.0 && junction->time_to_green(arm, t) >= crossing_time + 1.0;
  }
};

// Walks a path at `speed`, standing `duration` at each stop (sorted by s), to the end of the
// path; arc length and speed every dt from t = 0, samples + 1 values.
void simulate_walk(Scene::Track& track, const std::vector<Stop>& stops, double speed, int samples, double dt) {
  track.s.resize(size_t(samples) + 1);
  track.v.resize(size_t(samples) + 1);
  const double end = std::max(0.0, track.path.length() - 0.3);
  double s = 0, v = 0, standing_until = -1;
  size_t next_stop = 0;
  const Stop* standing_at = nullptr;
  if (!stops.empty() && stops[0].s <= 1e-9) {
    standing_until = stops[0].duration;
    standing_at = &stops[0];
    next_stop = 1;
  }
  for (int k = 0; k <= samples; ++k) {
    const double t = k * dt;
    track.s[size_t(k)] = s;
    track.v[size_t(k)] = v;
    if (t < standing_until) continue;
    if (standing_at != nullptr && !standing_at->may_go(t)) continue;
    standing_at = nullptr;
    while (next_stop < stops.size() && stops[next_stop].s <= s + 1e-6) ++next_stop;
    const bool real_stop = next_stop < stops.size();
    const double stop_at = real_stop ? std::min(stops[next_stop].s, end) : end;
    const double distance = stop_at - s;
    const double target = std::min(speed, std::sqrt(2.0 * kWalkAccel * std::max(0.0, distance)));
    const double v_next = target > v ? std::min(target, v + kWalkAccel * dt) : std::max(target, v - 2.0 * kWalkAccel * dt);
    const double displacement = 0.5 * (v + v_next) * dt;
    if (displacement >= distance - 0.01) {
      s = stop_at;
      v = 0;
      standing_until = real_stop ? t + dt + stops[next_stop].duration : kInf;
      if (real_stop) standing_at = &stops[next_stop++];
    } else {
      s += displacement;
      v = v_next;
    }
  }
}

// Pedestrians on the sidewalks, none closer than 0.9 m to another at any time (checked every
// 0.25 s); crossing_busy gets, per crosswalk, the times someone is on the road there.
std::vector<Scene::Track> make_pedestrians(const Town& town, const SceneConfig& config, int samples, double dt, Rng& rng,
                                           std::vector<std::vector<TimeInterval>>& crossing_busy) {
  const std::vector<Sidewalk>& sidewalks = town.sidewalks();
  std::vector<double> cumulative;
  double total_length = 0;
  for (const Sidewalk& sidewalk : sidewalks) cumulative.push_back(total_length += sidewalk.path.length());
  const int wanted = int(std::lround(total_length * config.pedestrians_per_100m / 100.0));
  const int check_stride = std::max(1, int(std::lround(0.25 / dt)));
  const double road_edge_inset = town.sidewalk_offset() - town.road_half_width() - 0.7;  // walking line to the kerb, less the body

  struct Footprints {
    std::vector<std::array<double, 2>> positions;  // every check_stride samples
    double min_x, min_y, max_x, max_y;
  };
  std::vector<Footprints> accepted;
  std::vector<Scene::Track> pedestrians;
  for (int attempt = 0; attempt < 4 * wanted && int(pedestrians.size()) < wanted; ++attempt) {
    const double pick = rng.uniform(0.0, total_length);
    const int32_t sidewalk = int32_t(std::upper_bound(cumulative.begin(), cumulative.end(), pick) - cumulative.begin());
    const Path& line = sidewalks[size_t(std::min<size_t>(size_t(sidewalk), sidewalks.size() - 1))].path;
    const double s0 = rng.uniform(0.0, line.length());
    const int direction = rng.uniform() < 0.5 ? 1 : -1;
    const bool standing = rng.uniform() < config.standing_pedestrian_fraction;
    const double speed = rng.uniform(1.0, 1.6), right = rng.uniform(0.3, 1.0);
    const double initial_wait = rng.uniform() < 0.15 ? rng.uniform(2.0, 10.0) : 0.0;
    Scene::Track track;
    track.width = rng.uniform(0.5, 0.7);
    track.length = rng.uniform(0.6, 0.8);
    track.height = rng.uniform(1.6, 1.9);
    struct Crossing {
      int32_t crosswalk;
      double s_begin, s_end;
    };
    std::vector<Crossing> crossings;
    if (standing) {
      const Pose2D p = line.pose_at(s0);
      const double lateral = rng.uniform(-1.2, 1.2), yaw = rng.uniform(-kPi, kPi);
      track.path = Path({p.x - std::sin(p.yaw) * lateral, p.y + std::cos(p.yaw) * lateral, yaw});
      track.path.add_line(1.0);
      track.s.assign(size_t(samples) + 1, 0.0);
      track.v.assign(size_t(samples) + 1, 0.0);
    } else {
      const WalkPlan plan = plan_walk(town, int32_t(std::min<size_t>(size_t(sidewalk), sidewalks.size() - 1)), s0,
                                      direction, speed * config.duration_s + 5.0, rng);
      if (plan.points.size() < 2) continue;
      std::vector<double> vertex_s;
      track.path = rounded_path(offset_to_right(plan.points, right), 0.8, vertex_s);
      std::vector<Stop> stops;  // by arc length; one at most at the start
      if (initial_wait > 0.0) stops.push_back({0.0, initial_wait});
      for (size_t i = 0; i < plan.points.size(); ++i) {
        const bool crossing = plan.crossings[i] >= 0 && i + 1 < plan.points.size();
        if (plan.waits[i] <= 0.0 && !crossing) continue;
        Stop stop;
        stop.s = vertex_s[i];
        stop.duration = plan.waits[i];
        if (crossing) {
          const Crosswalk& crosswalk = town.crosswalks()[size_t(plan.crossings[i])];
          stop.junction = &town.junctions()[size_t(crosswalk.junction)];
          stop.arm = crosswalk.arm;
          stop.crossing_time = (vertex_s[i + 1] - vertex_s[i]) / speed + 2.0;
          crossings.push_back({plan.crossings[i], vertex_s[i] + road_edge_inset, vertex_s[i + 1] - road_edge_inset});
        }
        if (!stops.empty() && stop.s <= stops.back().s + 1e-9) {  // two stops at the start: one, as long as both
          stop.duration = std::max(stop.duration, stops.back().duration);
          stops.back() = stop;
        } else {
          stops.push_back(stop);
        }
      }
      simulate_walk(track, stops, speed, samples, dt);
    }
    Footprints footprints;
    footprints.min_x = footprints.min_y = kInf;
    footprints.max_x = footprints.max_y = -kInf;
    for (int k = 0; k <= samples; k += check_stride) {
      const Pose2D p = track.path.pose_at(track.s[size_t(k)]);
      footprints.positions.push_back({p.x, p.y});
      footprints.min_x = std::min(footprints.min_x, p.x), footprints.max_x = std::max(footprints.max_x, p.x);
      footprints.min_y = std::min(footprints.min_y, p.y), footprints.max_y = std::max(footprints.max_y, p.y);
    }
    bool collides = false;
    for (const Footprints& other : accepted) {
      if (other.min_x > footprints.max_x + 1.0 || other.max_x < footprints.min_x - 1.0 ||
          other.min_y > footprints.max_y + 1.0 || other.max_y < footprints.min_y - 1.0) {
        continue;
      }
      for (size_t k = 0; k < footprints.positions.size() && !collides; ++k) {
        const double dx = other.positions[k][0] - footprints.positions[k][0];
        const double dy = other.positions[k][1] - footprints.positions[k][1];
        collides = dx * dx + dy * dy < 0.9 * 0.9;
      }
      if (collides) break;
    }
    if (collides) continue;
    for (const Crossing& crossing : crossings) {  // the times this pedestrian is on the road, padded
      double begin = kInf, end = -kInf;
      for (int k = 0; k <= samples; ++k) {
        const double s = track.s[size_t(k)];
        if (s >= crossing.s_begin && s <= crossing.s_end) {
          begin = std::min(begin, k * dt);
          end = std::max(end, k * dt);
        }
      }
      if (begin <= end) crossing_busy[size_t(crossing.crosswalk)].push_back({begin - 0.5, end + 0.5});
    }
    accepted.push_back(std::move(footprints));
    pedestrians.push_back(std::move(track));
  }
  return pedestrians;
}

}  // namespace

Scene::Scene(const Town& town, uint64_t seed, const SceneConfig& config) : duration_(config.duration_s) {
  PNP_CHECK(config.duration_s > 0.0, "synth::SceneConfig: duration_s must be positive, got ", config.duration_s);
  PNP_CHECK(config.parked_car_fraction > 0.0 && config.parked_car_fraction < 1.0,
            "synth::SceneConfig: parked_car_fraction must be in (0, 1), got ", config.parked_car_fraction);
  const int samples = std::max(1, int(std::lround(duration_ / 0.05)));
  sample_dt_ = duration_ / samples;
  Rng rng(seed);
  Rng parked_rng(rng.next_u64());
  Rng pedestrian_rng(rng.next_u64());
  Rng traffic_rng(rng.next_u64());
  Rng ego_rng(rng.next_u64());

  parked_cars_ = place_parked_cars(town, config.parking_occupancy, parked_rng);
  std::vector<std::vector<TimeInterval>> crossing_busy(town.crosswalks().size());
  pedestrians_ = make_pedestrians(town, config, samples, sample_dt_, pedestrian_rng, crossing_busy);

  // Moving cars: as many as make parked_car_fraction of all cars, spread over the lanes at rest at
  // the start of the warm-up; each gets a random route long enough for the whole run.
  const double parked = double(parked_cars_.size()), fraction = config.parked_car_fraction;
  const int wanted = std::max(2, int(std::lround(parked * (1.0 - fraction) / fraction)) + 1);  // +1: the ego
  const int warmup_steps = int(std::lround(std::max(0.0, config.warmup_s) / sample_dt_));
  const double route_length = (warmup_steps + samples) * sample_dt_ * 13.0 + 100.0;
  std::vector<double> lane_cumulative;
  double lane_total = 0;
  for (const Lane& lane : town.lanes()) lane_cumulative.push_back(lane_total += lane.path.length());
  std::vector<std::vector<std::array<double, 2>>> on_lane(town.lanes().size());  // (centre s, length) of placed cars
  std::vector<SimCar> cars;
  for (int attempt = 0; attempt < 20 * wanted && int(cars.size()) < wanted; ++attempt) {
    const double pick = traffic_rng.uniform(0.0, lane_total);
    const size_t lane = std::min(size_t(std::upper_bound(lane_cumulative.begin(), lane_cumulative.end(), pick) -
                                        lane_cumulative.begin()),
                                 town.lanes().size() - 1);
    double width = 0, length = 0, height = 0;
    sample_car_size(traffic_rng, width, length, height);
    const double lane_length = town.lanes()[lane].path.length();
    const double s = traffic_rng.uniform(0.5 * length + 1.0, lane_length - 0.5 * length - 1.0);
    const double desired_speed = traffic_rng.uniform(7.0, 12.0), dwell = traffic_rng.uniform(0.8, 2.0);
    bool room = true;
    for (const auto& other : on_lane[lane]) room = room && std::abs(other[0] - s) >= 0.5 * (other[1] + length) + 6.0;
    if (!room) continue;
    SimCar car = make_route(town, int32_t(lane), route_length, traffic_rng);
    car.width = width;
    car.length = length;
    car.height = height;
    car.desired_speed = desired_speed;
    car.stop_dwell_s = dwell;
    car.s = s;
    on_lane[lane].push_back({s, length});
    cars.push_back(std::move(car));
  }
  TrafficSimulation simulation(town, cars, crossing_busy);
  for (int step = 0; step <= warmup_steps + samples; ++step) {
    if (step >= warmup_steps) {
      for (SimCar& car : cars) {
        car.s_samples.push_back(car.s);
        car.v_samples.push_back(car.v);
      }
    }
    if (step < warmup_steps + samples) simulation.step((step - warmup_steps) * sample_dt_, sample_dt_);
  }

  // The ego is one of the cars that drive at least kEgoMinDistance during the scene (or, if too few
  // do, of those that drive furthest) with the most cars within 50 m on average (where a detector
  // has work), a turn on the way counting as a few more.
  std::vector<std::array<double, 2>> car_positions;  // at 5 times over the scene: parked cars, then moving ones
  const int position_times = 5;
  for (int q = 0; q < position_times; ++q) {
    const size_t k = size_t(q * samples / (position_times - 1));
    for (const Box& box : parked_cars_) car_positions.push_back({box.x, box.y});
    for (const SimCar& car : cars) {
      const Pose2D p = car.path.pose_at(car.s_samples[k]);
      car_positions.push_back({p.x, p.y});
    }
  }
  const size_t per_time = parked_cars_.size() + cars.size();
  std::vector<std::pair<double, size_t>> ranking;
  for (size_t i = 0; i < cars.size(); ++i) {
    const SimCar& car = cars[i];
    const double begin = car.s_samples.front(), end = car.s_samples.back();
    bool turns = false;
    for (size_t k = 1; k < car.pieces.size(); k += 2) {
      turns = turns || (car.turns[k] != 0 && car.piece_start[k + 1] > begin && car.piece_start[k] < end);
    }
    int nearby = 0;
    for (int q = 0; q < position_times; ++q) {
      const std::array<double, 2>& me = car_positions[size_t(q) * per_time + parked_cars_.size() + i];
      for (size_t j = 0; j < per_time; ++j) {
        const std::array<double, 2>& other = car_positions[size_t(q) * per_time + j];
        const double dx = other[0] - me[0], dy = other[1] - me[1];
        nearby += dx * dx + dy * dy < 50.0 * 50.0 ? 1 : 0;
      }
    }
    const double score = double(nearby) / position_times + (turns ? 5.0 : 0.0);
    ranking.push_back({end - begin >= kEgoMinDistance ? score : -1e6 + (end - begin), i});
  }
  std::sort(ranking.begin(), ranking.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first > b.first : a.second < b.second;
  });
  const size_t ego_index = ranking[size_t(ego_rng.randint(0, int64_t(std::min<size_t>(5, ranking.size()))))].second;
  for (size_t i = 0; i < cars.size(); ++i) {
    Track track;
    track.path = std::move(cars[i].path);
    track.s = std::move(cars[i].s_samples);
    track.v = std::move(cars[i].v_samples);
    track.width = cars[i].width;
    track.length = cars[i].length;
    track.height = cars[i].height;
    if (i == ego_index) {
      ego_ = std::move(track);
    } else {
      moving_cars_.push_back(std::move(track));
    }
  }
  ego_rear_axle_offset_ = 0.5 * ego_.length - 0.9;  // rear overhang ~0.9 m
}

void Scene::evaluate(const Track& track, double t, double& s, double& v) const {
  const size_t last = track.s.size() - 1;
  const double u = std::clamp(t, 0.0, duration_) / sample_dt_;
  const size_t k = std::min(size_t(u), last - 1);
  const double tau = std::clamp(u - double(k), 0.0, 1.0);
  const double s0 = track.s[k], s1 = track.s[k + 1];
  const double d0 = track.v[k] * sample_dt_, d1 = track.v[k + 1] * sample_dt_;
  const double tau2 = tau * tau, tau3 = tau2 * tau;
  s = (2 * tau3 - 3 * tau2 + 1) * s0 + (tau3 - 2 * tau2 + tau) * d0 + (-2 * tau3 + 3 * tau2) * s1 + (tau3 - tau2) * d1;
  const double ds_dtau =
      (6 * tau2 - 6 * tau) * s0 + (3 * tau2 - 4 * tau + 1) * d0 + (-6 * tau2 + 6 * tau) * s1 + (3 * tau2 - 2 * tau) * d1;
  v = std::max(0.0, ds_dtau / sample_dt_);
}

Pose2D Scene::ego_pose(double t) const {
  double s = 0, v = 0;
  evaluate(ego_, t, s, v);
  const Pose2D p = ego_.path.pose_at(s - ego_rear_axle_offset_);
  return {p.x, p.y, wrap_angle(p.yaw)};
}

Box Scene::ego_box(double t) const {
  double s = 0, v = 0;
  evaluate(ego_, t, s, v);
  const Pose2D p = ego_.path.pose_at(s);
  return {p.x, p.y, 0.5 * ego_.height, wrap_angle(p.yaw), ego_.width, ego_.length, ego_.height};
}

int32_t Scene::actor_count() const {
  return int32_t(moving_cars_.size() + parked_cars_.size() + pedestrians_.size());
}

std::vector<ActorState> Scene::actors(double t) const {
  std::vector<ActorState> out;
  out.reserve(size_t(actor_count()));
  auto moving_actor = [&](const Track& track, ActorKind kind) {
    double s = 0, v = 0;
    evaluate(track, t, s, v);
    const Pose2D p = track.path.pose_at(s);
    ActorState actor;
    actor.actor_id = int32_t(out.size());
    actor.kind = kind;
    actor.box = {p.x, p.y, 0.5 * track.height, wrap_angle(p.yaw), track.width, track.length, track.height};
    actor.vx = v * std::cos(p.yaw);
    actor.vy = v * std::sin(p.yaw);
    if (kind == ActorKind::Car) {
      actor.attribute = v < kStoppedSpeed ? "vehicle.stopped" : "vehicle.moving";
    } else {
      actor.attribute = v < kStandingSpeed ? "pedestrian.standing" : "pedestrian.moving";
    }
    out.push_back(actor);
  };
  for (const Track& track : moving_cars_) moving_actor(track, ActorKind::Car);
  for (const Box& box : parked_cars_) {
    ActorState actor;
    actor.actor_id = int32_t(out.size());
    actor.kind = ActorKind::Car;
    actor.box = box;
    actor.attribute = "vehicle.parked";
    out.push_back(actor);
  }
  for (const Track& track : pedestrians_) moving_actor(track, ActorKind::Pedestrian);
  return out;
}

}  // namespace pnp::synth
