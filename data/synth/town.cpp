// The town (see world.h): the road grid with the ring road's rounded corners, junction arms and
// controls, lanes and the turns through junctions, crossings and which turns conflict, sidewalks,
// buildings and walls, the ground-surface raster and the drivable-area mask.
#include <algorithm>
#include <cmath>
#include <vector>

#include "autograd/error.h"
#include "data/synth/world.h"
#include "data/synth/world_internal.h"

namespace pnp::synth {

using detail::arm_index;
using detail::distance_to_footprint;
using detail::footprint_radius;
using detail::kInf;
using detail::kPi;
using detail::wrap_angle;

namespace detail {

int32_t arm_index(const Junction& junction, int32_t road) {
  for (size_t a = 0; a < junction.arms.size(); ++a) {
    if (junction.arms[a].road == road) return int32_t(a);
  }
  PNP_CHECK(false, "synth::Town: road ", road, " has no arm at junction (", junction.x, ", ", junction.y, ")");
  return -1;
}

}  // namespace detail

namespace {

// A uint8 raster on the ground: cell (row, col) covers x in [x0 + col*res, +res) and
// y in [y0 + row*res, +res) (row 0 = smallest y).
struct Raster {
  double x0 = 0, y0 = 0, res = 1;
  int rows = 0, cols = 0;
  std::vector<uint8_t> cells;

  Raster(double min_x, double min_y, double max_x, double max_y, double resolution) : x0(min_x), y0(min_y), res(resolution) {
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
  PNP_CHECK(config.roads_per_axis >= 3, "synth::TownConfig: roads_per_axis must be at least 3, got ", config.roads_per_axis);
  const double crosswalk_far_edge = sidewalk_offset() + config.crosswalk_width_m;
  PNP_CHECK(config.stop_line_setback_m >= crosswalk_far_edge + 0.5, "synth::TownConfig: stop_line_setback_m (", config.stop_line_setback_m,
            ") must leave room for the crossing, which reaches ", crosswalk_far_edge, " m from the junction centre");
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

namespace {

struct StraightRoad {  // a grid road between two neighbouring junctions
  int32_t from, to;
  bool removable;  // both ends are 4-way junctions inside the ring
  Path centreline;
};

// Leave out a few interior pieces; each of their junctions keeps at least three arms.
std::vector<bool> choose_removed_roads(const std::vector<StraightRoad>& straight, size_t junction_count, int wanted, Rng& rng) {
  std::vector<int> degree(junction_count, 0);
  std::vector<size_t> candidates;
  for (size_t k = 0; k < straight.size(); ++k) {
    ++degree[size_t(straight[k].from)];
    ++degree[size_t(straight[k].to)];
    if (straight[k].removable) candidates.push_back(k);
  }
  std::vector<bool> removed(straight.size(), false);
  int removed_count = 0;
  for (int attempt = 0; attempt < 100 && removed_count < wanted && !candidates.empty(); ++attempt) {
    const size_t k = candidates[size_t(rng.randint(0, int64_t(candidates.size())))];
    const size_t a = size_t(straight[k].from), b = size_t(straight[k].to);
    if (removed[k] || degree[a] < 4 || degree[b] < 4) continue;
    removed[k] = true;
    --degree[a];
    --degree[b];
    ++removed_count;
  }
  return removed;
}

}  // namespace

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
  const std::vector<bool> removed = choose_removed_roads(straight, junctions_.size(), config_.removed_roads, rng);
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
        PNP_CHECK(std::hypot(end.x - to.x, end.y - to.y) < 0.05, "synth::Town: the turn at junction (", junction.x, ", ", junction.y,
                  ") misses its lane by ", std::hypot(end.x - to.x, end.y - to.y), " m");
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

void Town::place_building_row(Rng& rng, double along_min, double along_max, double frontage, double inward, bool along_x,
                              double max_depth) {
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
  const double max_depth = 20.0, row_reach = max_depth + 2.5 + 1.0;              // deepest building + setback + room
  const size_t n = grid_x_.size();
  for (size_t j = 0; j + 1 < n; ++j) {
    for (size_t i = 0; i + 1 < n; ++i) {
      const double x0 = grid_x_[i] + block_edge, x1 = grid_x_[i + 1] - block_edge;
      const double y0 = grid_y_[j] + block_edge, y1 = grid_y_[j + 1] - block_edge;
      const double depth_x_rows = std::min(max_depth, 0.5 * (y1 - y0) - 3.5);
      const double depth_y_rows = std::min(max_depth, 0.5 * (x1 - x0) - 3.5);
      place_building_row(rng, x0, x1, y0, 1.0, true, depth_x_rows);                            // along the road below the block
      place_building_row(rng, x0, x1, y1, -1.0, true, depth_x_rows);                           // above
      place_building_row(rng, y0 + row_reach, y1 - row_reach, x0, 1.0, false, depth_y_rows);   // left
      place_building_row(rng, y0 + row_reach, y1 - row_reach, x1, -1.0, false, depth_y_rows);  // right
      for (int attempt = 0; attempt < 3; ++attempt) {                                          // something in the courtyard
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

std::vector<uint8_t> Town::drivable_mask(double resolution_m, int& rows, int& cols, double& origin_x, double& origin_y) const {
  PNP_CHECK(resolution_m > 0.0, "synth::Town::drivable_mask: resolution must be positive, got ", resolution_m);
  origin_x = std::floor(min_x_);
  origin_y = std::floor(min_y_);
  Raster raster(origin_x, origin_y, std::ceil(max_x_), std::ceil(max_y_), resolution_m);
  for (const Road& road : roads_) raster.paint_band(road.centreline, road_half_width(), 255);
  rows = raster.rows;
  cols = raster.cols;
  std::vector<uint8_t> image(raster.cells.size());
  for (int row = 0; row < rows; ++row) {  // flip: image row 0 is the largest y
    std::copy_n(raster.cells.begin() + std::ptrdiff_t(row) * cols, cols, image.begin() + std::ptrdiff_t(rows - 1 - row) * cols);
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

}  // namespace pnp::synth
