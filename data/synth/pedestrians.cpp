// Pedestrians (see world_internal.h): random walks over the sidewalks, round corners and over
// crossings, turned into paths with rounded corners and walked with stops (waiting for the lights
// at crossings); no two pedestrians come too close.
#include <algorithm>
#include <array>
#include <cmath>
#include <utility>
#include <vector>

#include "data/synth/world_internal.h"

namespace pnp::synth::detail {
namespace {

constexpr double kWalkAccel = 1.0;          // m/s^2, pedestrians starting and stopping
constexpr double kCrossProbability = 0.15;  // that a pedestrian reaching a junction crosses the road there

// The sidewalk on `side` (+1 left, -1 right) of road `road`, as Town::build_sidewalks numbers them.
int32_t sidewalk_index(int32_t road, int32_t side) { return 2 * road + (side > 0 ? 0 : 1); }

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
      normal = dot > -0.9 ? std::array<double, 2>{(in[0] + out_normal[0]) / (1.0 + dot), (in[1] + out_normal[1]) / (1.0 + dot)} : in;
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

struct Footprints {                              // where a pedestrian is at the checked times
  std::vector<std::array<double, 2>> positions;  // every check_stride samples
  double min_x, min_y, max_x, max_y;
};

Footprints sample_footprints(const Scene::Track& track, int samples, int check_stride) {
  Footprints footprints;
  footprints.min_x = footprints.min_y = kInf;
  footprints.max_x = footprints.max_y = -kInf;
  for (int k = 0; k <= samples; k += check_stride) {
    const Pose2D p = track.path.pose_at(track.s[size_t(k)]);
    footprints.positions.push_back({p.x, p.y});
    footprints.min_x = std::min(footprints.min_x, p.x), footprints.max_x = std::max(footprints.max_x, p.x);
    footprints.min_y = std::min(footprints.min_y, p.y), footprints.max_y = std::max(footprints.max_y, p.y);
  }
  return footprints;
}

// True when the pedestrian comes closer than 0.9 m to an accepted one at a checked time.
bool collides_with_any(const Footprints& footprints, const std::vector<Footprints>& accepted) {
  bool collides = false;
  for (const Footprints& other : accepted) {
    if (other.min_x > footprints.max_x + 1.0 || other.max_x < footprints.min_x - 1.0 || other.min_y > footprints.max_y + 1.0 ||
        other.max_y < footprints.min_y - 1.0) {
      continue;
    }
    for (size_t k = 0; k < footprints.positions.size() && !collides; ++k) {
      const double dx = other.positions[k][0] - footprints.positions[k][0];
      const double dy = other.positions[k][1] - footprints.positions[k][1];
      collides = dx * dx + dy * dy < 0.9 * 0.9;
    }
    if (collides) break;
  }
  return collides;
}

struct Crossing {  // where a walk is on the road, over a crosswalk (arc lengths of its path)
  int32_t crosswalk;
  double s_begin, s_end;
};

// The stops of a walk along its rounded path (vertex_s: the arc length next to each point of the
// plan): an initial wait, the plan's waits and one before every crossing, whose stretch on the
// road goes to `crossings`.
std::vector<Stop> walk_stops(const Town& town, const WalkPlan& plan, const std::vector<double>& vertex_s, double initial_wait, double speed,
                             double road_edge_inset, std::vector<Crossing>& crossings) {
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
  return stops;
}

// Adds to crossing_busy the times the walker is on the road at each of its crossings.
void add_busy_times(const Scene::Track& track, const std::vector<Crossing>& crossings, int samples, double dt,
                    std::vector<std::vector<TimeInterval>>& crossing_busy) {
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
}

}  // namespace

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
    std::vector<Crossing> crossings;
    if (standing) {
      const Pose2D p = line.pose_at(s0);
      const double lateral = rng.uniform(-1.2, 1.2), yaw = rng.uniform(-kPi, kPi);
      track.path = Path({p.x - std::sin(p.yaw) * lateral, p.y + std::cos(p.yaw) * lateral, yaw});
      track.path.add_line(1.0);
      track.s.assign(size_t(samples) + 1, 0.0);
      track.v.assign(size_t(samples) + 1, 0.0);
    } else {
      const WalkPlan plan = plan_walk(town, int32_t(std::min<size_t>(size_t(sidewalk), sidewalks.size() - 1)), s0, direction,
                                      speed * config.duration_s + 5.0, rng);
      if (plan.points.size() < 2) continue;
      std::vector<double> vertex_s;
      track.path = rounded_path(offset_to_right(plan.points, right), 0.8, vertex_s);
      const std::vector<Stop> stops = walk_stops(town, plan, vertex_s, initial_wait, speed, road_edge_inset, crossings);
      simulate_walk(track, stops, speed, samples, dt);
    }
    Footprints footprints = sample_footprints(track, samples, check_stride);
    if (collides_with_any(footprints, accepted)) continue;
    add_busy_times(track, crossings, samples, dt, crossing_busy);
    accepted.push_back(std::move(footprints));
    pedestrians.push_back(std::move(track));
  }
  return pedestrians;
}

}  // namespace pnp::synth::detail
