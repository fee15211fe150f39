// The synthetic world and its LiDAR: determinism by seed, a town with curves and junctions,
// traffic that never overlaps and stays on the roads, nuScenes-like attribute mix and density, smooth
// motion, plausible sweeps, occlusion and visibility, and points that land on the static geometry.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <map>
#include <set>
#include <string>
#include <thread>

#include "data/synth/lidar.h"
#include "data/synth/world.h"

using namespace pnp;
using namespace pnp::synth;

namespace {

const Town& test_town() {
  static const Town town(7);
  return town;
}

const Scene& test_scene() {
  static const Scene scene(test_town(), 11);
  return scene;
}

// The LiDAR's pose: the ego pose on the ground, then a nuScenes-like mounting (0.94 m forward,
// 1.84 m up, turned -90 degrees about z so that sensor +x is the ego's right).
RigidTransform sensor_pose(const Pose2D& ego) {
  RigidTransform ego_to_global;
  ego_to_global.rotation = Eigen::AngleAxisd(ego.yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  ego_to_global.translation = {ego.x, ego.y, 0.0};
  RigidTransform mounting;
  mounting.rotation = Eigen::AngleAxisd(-0.5 * M_PI, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  mounting.translation = {0.94, 0.0, 1.84};
  return ego_to_global * mounting;
}

// Separating-axis test of two footprints, written here independently of the library's helper;
// boxes that only touch (overlap below 1 mm) do not count.
bool footprints_intersect(const Box& a, const Box& b) {
  auto corners = [](const Box& box) {
    const Eigen::Vector2d along(std::cos(box.yaw), std::sin(box.yaw)), across(-std::sin(box.yaw), std::cos(box.yaw));
    std::array<Eigen::Vector2d, 4> out;
    int k = 0;
    for (const double l : {-0.5, 0.5}) {
      for (const double w : {-0.5, 0.5}) out[size_t(k++)] = Eigen::Vector2d(box.x, box.y) + l * box.length * along + w * box.width * across;
    }
    return out;
  };
  const auto ca = corners(a), cb = corners(b);
  const std::array<Eigen::Vector2d, 4> axes = {
      Eigen::Vector2d(std::cos(a.yaw), std::sin(a.yaw)), Eigen::Vector2d(-std::sin(a.yaw), std::cos(a.yaw)),
      Eigen::Vector2d(std::cos(b.yaw), std::sin(b.yaw)), Eigen::Vector2d(-std::sin(b.yaw), std::cos(b.yaw))};
  for (const Eigen::Vector2d& axis : axes) {
    double a_min = 1e18, a_max = -1e18, b_min = 1e18, b_max = -1e18;
    for (const auto& c : ca) a_min = std::min(a_min, c.dot(axis)), a_max = std::max(a_max, c.dot(axis));
    for (const auto& c : cb) b_min = std::min(b_min, c.dot(axis)), b_max = std::max(b_max, c.dot(axis));
    if (a_max < b_min + 1e-3 || b_max < a_min + 1e-3) return false;
  }
  return true;
}

double box_distance(const Box& a, const Box& b) { return std::hypot(a.x - b.x, a.y - b.y); }

bool same_actor(const ActorState& a, const ActorState& b) {
  return a.actor_id == b.actor_id && a.kind == b.kind && a.box.x == b.box.x && a.box.y == b.box.y && a.box.z == b.box.z &&
         a.box.yaw == b.box.yaw && a.box.width == b.box.width && a.box.length == b.box.length && a.box.height == b.box.height &&
         a.vx == b.vx && a.vy == b.vy && std::strcmp(a.attribute, b.attribute) == 0;
}

// Distance from p to the surface of a box (3-D, global frame).
double distance_to_surface(const Box& box, const Eigen::Vector3d& p) {
  const double c = std::cos(box.yaw), s = std::sin(box.yaw);
  const double dx = p.x() - box.x, dy = p.y() - box.y;
  const Eigen::Vector3d local(c * dx + s * dy, -s * dx + c * dy, p.z() - box.z);
  const Eigen::Vector3d half(0.5 * box.length, 0.5 * box.width, 0.5 * box.height);
  const Eigen::Vector3d outside = (local.cwiseAbs() - half).cwiseMax(0.0);
  if (outside.norm() > 0) return outside.norm();
  return (half - local.cwiseAbs()).minCoeff();  // inside: distance to the nearest face
}

std::vector<Eigen::Vector3d> global_points(const LidarSweep& sweep, const RigidTransform& sensor_to_global) {
  std::vector<Eigen::Vector3d> out;
  for (int64_t i = 0; i < sweep.size(); ++i) {
    const float* p = &sweep.points[size_t(i) * 5];
    out.push_back(sensor_to_global.apply(Eigen::Vector3d(p[0], p[1], p[2])));
  }
  return out;
}

// A pose in the middle of the longest lane, driving along it.
Pose2D middle_of_longest_lane(const Town& town) {
  const Lane* longest = &town.lanes()[0];
  for (const Lane& lane : town.lanes()) {
    if (lane.path.length() > longest->path.length()) longest = &lane;
  }
  return longest->path.pose_at(0.5 * longest->path.length());
}

Box car_ahead(const Pose2D& pose, double distance) {
  Box box;
  box.x = pose.x + distance * std::cos(pose.yaw);
  box.y = pose.y + distance * std::sin(pose.yaw);
  box.yaw = pose.yaw;
  box.width = 1.9;
  box.length = 4.6;
  box.height = 1.6;
  box.z = 0.8;
  return box;
}

}  // namespace

TEST(SynthTown, HasCurvesJunctionsAndAConsistentLaneGraph) {
  const Town& town = test_town();
  bool curved = false;
  for (const Road& road : town.roads()) {
    for (const PathSegment& segment : road.centreline.segments()) curved = curved || segment.curvature != 0.0;
  }
  EXPECT_TRUE(curved) << "no curved road";
  std::map<size_t, int> by_degree;
  size_t arms = 0;
  for (const Junction& junction : town.junctions()) {
    ++by_degree[junction.arms.size()];
    arms += junction.arms.size();
  }
  EXPECT_GE(by_degree[4], 3);
  EXPECT_GE(by_degree[3], 3);
  EXPECT_EQ(town.crosswalks().size(), arms);
  EXPECT_EQ(town.sidewalks().size(), 2 * town.roads().size());
  for (const Connector& connector : town.connectors()) {  // turns join the lanes they connect
    const Pose2D from = town.lanes()[size_t(connector.from_lane)].path.end();
    const Pose2D to = town.lanes()[size_t(connector.to_lane)].path.start();
    EXPECT_LT(std::hypot(connector.path.start().x - from.x, connector.path.start().y - from.y), 1e-6);
    EXPECT_LT(std::hypot(connector.path.end().x - to.x, connector.path.end().y - to.y), 0.05);
    EXPECT_LT(std::abs(std::remainder(connector.path.end().yaw - to.yaw, 2 * M_PI)), 1e-6);
  }
  int buildings = 0, walls = 0;
  for (const StaticBox& b : town.static_boxes()) {
    if (b.surface == Surface::Building) {
      ++buildings;
      EXPECT_GE(b.box.height, town.config().building_min_height_m - 1e-9);
      EXPECT_LE(b.box.height, town.config().building_max_height_m + 1e-9);
      EXPECT_NEAR(b.box.z, 0.5 * b.box.height, 1e-9);
    }
    if (b.surface == Surface::Wall) ++walls;
    EXPECT_FALSE(town.is_drivable(b.box.x, b.box.y)) << "a building or wall stands on a road";
  }
  EXPECT_GT(buildings, 100);
  EXPECT_GT(walls, 5);
}

TEST(SynthWorld, SameSeedGivesTheSameWorldAndSweep) {
  const Town town_a(5), town_b(5);
  ASSERT_EQ(town_a.static_boxes().size(), town_b.static_boxes().size());
  for (size_t i = 0; i < town_a.static_boxes().size(); ++i) {
    EXPECT_EQ(town_a.static_boxes()[i].box.x, town_b.static_boxes()[i].box.x);
    EXPECT_EQ(town_a.static_boxes()[i].box.height, town_b.static_boxes()[i].box.height);
  }
  const Scene scene_a(town_a, 3), scene_b(town_b, 3);
  ASSERT_EQ(scene_a.actor_count(), scene_b.actor_count());
  for (const double t : {0.0, 7.3, 20.0}) {
    const auto actors_a = scene_a.actors(t), actors_b = scene_b.actors(t);
    ASSERT_EQ(actors_a.size(), actors_b.size());
    for (size_t i = 0; i < actors_a.size(); ++i) ASSERT_TRUE(same_actor(actors_a[i], actors_b[i])) << "actor " << i << " t " << t;
    EXPECT_EQ(scene_a.ego_pose(t).x, scene_b.ego_pose(t).x);
    EXPECT_EQ(scene_a.ego_pose(t).yaw, scene_b.ego_pose(t).yaw);
  }
  Rng rng_a(42), rng_b(42);
  const LidarConfig config;
  const auto sweep_a = cast_sweep(town_a, scene_a.actors(4.0), sensor_pose(scene_a.ego_pose(4.0)), config, rng_a);
  const auto sweep_b = cast_sweep(town_b, scene_b.actors(4.0), sensor_pose(scene_b.ego_pose(4.0)), config, rng_b);
  EXPECT_EQ(sweep_a.points, sweep_b.points);
  EXPECT_EQ(sweep_a.actor_hits, sweep_b.actor_hits);
  EXPECT_EQ(sweep_a.visible_fraction, sweep_b.visible_fraction);
}

TEST(SynthWorld, DifferentSeedsDiffer) {
  const Town town_a(5), town_b(6);
  EXPECT_NE(town_a.static_boxes()[0].box.x, town_b.static_boxes()[0].box.x);
  const Scene scene_a(town_a, 3), scene_b(town_a, 4);
  EXPECT_GT(std::hypot(scene_a.ego_pose(0).x - scene_b.ego_pose(0).x, scene_a.ego_pose(0).y - scene_b.ego_pose(0).y), 1.0);
  const auto actors_a = scene_a.actors(0), actors_b = scene_b.actors(0);
  size_t differing = 0;
  for (size_t i = 0; i < std::min(actors_a.size(), actors_b.size()); ++i) differing += actors_a[i].box.x != actors_b[i].box.x;
  EXPECT_GT(differing, actors_a.size() / 2);
  Rng rng_a(1), rng_b(2);  // the same world and pose, other noise
  const auto actors = scene_a.actors(0);
  const auto sweep_a = cast_sweep(town_a, actors, sensor_pose(scene_a.ego_pose(0)), LidarConfig(), rng_a);
  const auto sweep_b = cast_sweep(town_a, actors, sensor_pose(scene_a.ego_pose(0)), LidarConfig(), rng_b);
  EXPECT_EQ(sweep_a.size(), sweep_b.size());
  EXPECT_NE(sweep_a.points, sweep_b.points);
}

TEST(SynthScene, CarsNeverOverlapEachOtherTheEgoOrBuildings) {
  const Town& town = test_town();
  const Scene& scene = test_scene();
  for (double t = 0.0; t <= scene.duration() + 1e-9; t += 2.5) {
    std::vector<ActorState> cars;
    for (const ActorState& actor : scene.actors(t)) {
      if (actor.kind == ActorKind::Car) cars.push_back(actor);
    }
    ActorState ego;
    ego.box = scene.ego_box(t);
    ego.actor_id = -1;
    cars.push_back(ego);
    for (size_t i = 0; i < cars.size(); ++i) {
      for (size_t j = i + 1; j < cars.size(); ++j) {
        if (box_distance(cars[i].box, cars[j].box) > 8.0) continue;
        EXPECT_FALSE(footprints_intersect(cars[i].box, cars[j].box))
            << "cars " << cars[i].actor_id << " and " << cars[j].actor_id << " overlap at t = " << t;
      }
      for (const StaticBox& building : town.static_boxes()) {
        if (box_distance(cars[i].box, building.box) > 40.0) continue;
        EXPECT_FALSE(footprints_intersect(cars[i].box, building.box)) << "car " << cars[i].actor_id << " in a building at t = " << t;
      }
    }
  }
}

TEST(SynthScene, PedestriansStayOnSidewalksAndCrossings) {
  const Town& town = test_town();
  const Scene& scene = test_scene();
  for (double t = 0.0; t <= scene.duration() + 1e-9; t += 1.0) {
    for (const ActorState& actor : scene.actors(t)) {
      if (actor.kind != ActorKind::Pedestrian) continue;
      if (town.is_drivable(actor.box.x, actor.box.y)) {
        bool on_crossing = false;
        for (const Crosswalk& crosswalk : town.crosswalks()) {
          Box area = crosswalk.area;
          area.length += 1.0;
          on_crossing = on_crossing || footprints_overlap(area, actor.box);
        }
        EXPECT_TRUE(on_crossing) << "pedestrian " << actor.actor_id << " on the road at t = " << t;
      }
      for (const StaticBox& building : town.static_boxes()) {
        if (box_distance(actor.box, building.box) > 30.0) continue;
        EXPECT_FALSE(footprints_intersect(actor.box, building.box)) << "pedestrian " << actor.actor_id << " in a building";
      }
    }
  }
}

TEST(SynthScene, EgoStaysOnTheDrivableMaskAndDrives) {
  const Town& town = test_town();
  const Scene& scene = test_scene();
  int rows = 0, cols = 0;
  double origin_x = 0, origin_y = 0;
  const double res = 0.2;
  const std::vector<uint8_t> mask = town.drivable_mask(res, rows, cols, origin_x, origin_y);
  ASSERT_EQ(mask.size(), size_t(rows) * size_t(cols));
  auto on_mask = [&](double x, double y) {
    const int col = int(std::floor((x - origin_x) / res)), row = rows - 1 - int(std::floor((y - origin_y) / res));
    return row >= 0 && row < rows && col >= 0 && col < cols && mask[size_t(row) * size_t(cols) + size_t(col)] == 255;
  };
  double driven = 0;
  Pose2D previous = scene.ego_pose(0);
  for (double t = 0.0; t <= scene.duration() + 1e-9; t += 0.25) {
    const Pose2D pose = scene.ego_pose(t);
    const Box body = scene.ego_box(t);
    EXPECT_TRUE(on_mask(pose.x, pose.y)) << "ego rear axle off the road at t = " << t;
    EXPECT_TRUE(on_mask(body.x, body.y)) << "ego body off the road at t = " << t;
    driven += std::hypot(pose.x - previous.x, pose.y - previous.y);
    previous = pose;
  }
  EXPECT_GT(driven, 60.0) << "the ego should drive through the town (5-12 m/s when moving)";
  EXPECT_LT(driven, 13.0 * scene.duration());
  // A building is not drivable; the mask's top row is the largest y.
  const Box& building = town.static_boxes()[0].box;
  EXPECT_FALSE(on_mask(building.x, building.y));
}

TEST(SynthScene, AboutSixtyPercentOfCarsAreParkedAndAllAttributesOccur) {
  const Scene& scene = test_scene();
  std::map<std::string, int> attributes;
  double parked_near = 0, cars_near = 0, pedestrians_near = 0;
  int samples = 0;
  for (double t = 0.0; t <= scene.duration() + 1e-9; t += 0.5) {
    const Pose2D ego = scene.ego_pose(t);
    int near_here = 0;
    for (const ActorState& actor : scene.actors(t)) {
      ++attributes[actor.attribute];
      const double speed = std::hypot(actor.vx, actor.vy);
      const std::string attribute = actor.attribute;
      if (actor.kind == ActorKind::Car) {
        EXPECT_TRUE(attribute == "vehicle.moving" || attribute == "vehicle.stopped" || attribute == "vehicle.parked");
        if (attribute == "vehicle.parked") {
          EXPECT_EQ(speed, 0.0);
        }
        if (attribute == "vehicle.stopped") {
          EXPECT_LT(speed, 0.3);
        }
        if (attribute == "vehicle.moving") {
          EXPECT_GE(speed, 0.3);
          EXPECT_LE(speed, 12.5);
        }
      } else {
        EXPECT_TRUE(attribute == "pedestrian.moving" || attribute == "pedestrian.standing");
        EXPECT_LE(speed, 1.7);
      }
      if (std::hypot(actor.box.x - ego.x, actor.box.y - ego.y) < 50.0) {
        ++near_here;
        if (actor.kind == ActorKind::Car) {
          ++cars_near;
          parked_near += attribute == "vehicle.parked";
        } else {
          ++pedestrians_near;
        }
      }
    }
    EXPECT_GE(near_here, 5) << "too few actors near the ego at t = " << t;
    ++samples;
  }
  for (const char* attribute : {"vehicle.moving", "vehicle.stopped", "vehicle.parked", "pedestrian.moving", "pedestrian.standing"}) {
    EXPECT_GT(attributes[attribute], 0) << attribute;
  }
  const double all_cars = attributes["vehicle.moving"] + attributes["vehicle.stopped"] + attributes["vehicle.parked"];
  const double parked_fraction = attributes["vehicle.parked"] / all_cars;
  EXPECT_GE(parked_fraction, 0.45);
  EXPECT_LE(parked_fraction, 0.75);
  EXPECT_GE(parked_near / cars_near, 0.35);
  EXPECT_LE(parked_near / cars_near, 0.85);
  EXPECT_GE(cars_near / samples, 15.0) << "cars within 50 m of the ego, on average";
  EXPECT_GE(pedestrians_near / samples, 5.0) << "pedestrians within 50 m of the ego, on average";
}

TEST(SynthScene, MotionIsSmoothAndActorsKeepTheirOrder) {
  const Scene& scene = test_scene();
  const double dt = 0.05;
  std::vector<ActorState> previous = scene.actors(0.0);
  ASSERT_EQ(int32_t(previous.size()), scene.actor_count());
  for (double t = dt; t <= scene.duration() + 1e-9; t += dt) {
    const std::vector<ActorState> current = scene.actors(t);
    ASSERT_EQ(current.size(), previous.size());
    for (size_t i = 0; i < current.size(); ++i) {
      ASSERT_EQ(current[i].actor_id, int32_t(i));
      ASSERT_EQ(current[i].kind, previous[i].kind);
      ASSERT_EQ(current[i].box.length, previous[i].box.length);
      // The velocity the scene reports matches the motion between samples.
      const double vx = (current[i].box.x - previous[i].box.x) / dt, vy = (current[i].box.y - previous[i].box.y) / dt;
      const double mean_vx = 0.5 * (current[i].vx + previous[i].vx), mean_vy = 0.5 * (current[i].vy + previous[i].vy);
      EXPECT_LT(std::hypot(vx - mean_vx, vy - mean_vy), 0.5) << "actor " << i << " at t = " << t;
      if (current[i].kind == ActorKind::Car) {
        EXPECT_LT(std::abs(std::remainder(current[i].box.yaw - previous[i].box.yaw, 2 * M_PI)) / dt, 1.5)
            << "car " << i << " turns too fast at t = " << t;
      }
    }
    previous = current;
  }
}

TEST(SynthLidar, SweepIsPlausible) {
  const Town& town = test_town();
  const Scene& scene = test_scene();
  const LidarConfig config;
  Rng rng(9);
  const std::vector<ActorState> actors = scene.actors(10.0);
  const LidarSweep sweep = cast_sweep(town, actors, sensor_pose(scene.ego_pose(10.0)), config, rng);
  ASSERT_EQ(sweep.points.size() % 5, 0u);
  EXPECT_GE(sweep.size(), 20000);
  EXPECT_LE(sweep.size(), 40000);
  const double ring_step = (config.elevation_max_deg - config.elevation_min_deg) / (config.beams - 1);
  std::set<int> rings;
  for (int64_t i = 0; i < sweep.size(); ++i) {
    const float* p = &sweep.points[size_t(i) * 5];
    for (int k = 0; k < 5; ++k) ASSERT_TRUE(std::isfinite(p[k]));
    const double range = std::sqrt(double(p[0]) * p[0] + double(p[1]) * p[1] + double(p[2]) * p[2]);
    EXPECT_LE(range, config.max_range_m + 0.2);
    EXPECT_GE(range, 1.0);
    EXPECT_GE(p[3], 0.0f);
    EXPECT_LE(p[3], 255.0f);
    const int ring = int(p[4]);
    ASSERT_EQ(float(ring), p[4]);
    ASSERT_GE(ring, 0);
    ASSERT_LT(ring, 32);
    rings.insert(ring);
    const double elevation = std::atan2(double(p[2]), std::hypot(double(p[0]), double(p[1]))) * 180.0 / M_PI;
    EXPECT_NEAR(elevation, config.elevation_min_deg + ring * ring_step, 0.01) << "ring 0 is the lowest beam";
  }
  EXPECT_EQ(rings.size(), 32u);
  ASSERT_EQ(sweep.actor_hits.size(), actors.size());
  ASSERT_EQ(sweep.visible_fraction.size(), actors.size());
  int64_t hits = 0;
  int seen_cars = 0, seen_pedestrians = 0;
  for (size_t i = 0; i < actors.size(); ++i) {
    hits += sweep.actor_hits[i];
    EXPECT_GE(sweep.visible_fraction[i], 0.0f);
    EXPECT_LE(sweep.visible_fraction[i], 1.0f);
    EXPECT_EQ(sweep.actor_hits[i] > 0, sweep.visible_fraction[i] > 0.0f);
    if (sweep.actor_hits[i] > 0) (actors[i].kind == ActorKind::Car ? seen_cars : seen_pedestrians) += 1;
  }
  EXPECT_LT(hits, sweep.size());
  EXPECT_GE(seen_cars, 5);
  EXPECT_GE(seen_pedestrians, 1);
}

TEST(SynthLidar, ABoxInFrontIsFullyVisibleAndOccludersHideIt) {
  Town town(7);
  const Pose2D ego = middle_of_longest_lane(town);
  const RigidTransform sensor = sensor_pose(ego);
  LidarConfig config;
  std::vector<ActorState> actors(1);
  actors[0].box = car_ahead(ego, 12.0);
  Rng rng(3);
  const LidarSweep clear = cast_sweep(town, actors, sensor, config, rng);
  EXPECT_GT(clear.actor_hits[0], 100);
  EXPECT_GT(clear.visible_fraction[0], 0.99f);
  // Its points are on its box.
  for (const Eigen::Vector3d& p : global_points(clear, sensor)) {
    if (p.z() < 0.05) continue;  // ground
    if (std::hypot(p.x() - actors[0].box.x, p.y() - actors[0].box.y) < 4.0) {
      EXPECT_LT(distance_to_surface(actors[0].box, p), 0.1);
    }
  }

  // Another car half way hides part of it.
  actors.resize(2);
  actors[1].box = car_ahead(ego, 6.0);
  actors[1].box.height = 1.2;
  actors[1].box.z = 0.6;
  actors[1].actor_id = 1;
  const LidarSweep behind_car = cast_sweep(town, actors, sensor, config, rng);
  EXPECT_LT(behind_car.actor_hits[0], clear.actor_hits[0]);
  EXPECT_LT(behind_car.visible_fraction[0], 0.9f);
  EXPECT_GT(behind_car.visible_fraction[1], 0.99f);

  // A wall in between hides it completely.
  actors.resize(1);
  StaticBox wall;
  wall.surface = Surface::Wall;
  wall.box = car_ahead(ego, 7.0);
  wall.box.length = 0.3;
  wall.box.width = 8.0;
  wall.box.height = 3.0;
  wall.box.z = 1.5;
  town.add_static_box(wall);
  const LidarSweep behind_wall = cast_sweep(town, actors, sensor, config, rng);
  EXPECT_EQ(behind_wall.actor_hits[0], 0);
  EXPECT_EQ(behind_wall.visible_fraction[0], 0.0f);

  // Out of range: no ray would reach it.
  Town open_town(7);
  actors[0].box = car_ahead(ego, config.max_range_m + 10.0);
  const LidarSweep far = cast_sweep(open_town, actors, sensor, config, rng);
  EXPECT_EQ(far.actor_hits[0], 0);
  EXPECT_EQ(far.visible_fraction[0], 0.0f);
}

TEST(SynthLidar, StaticPointsLandOnTheSameGeometryFromTwoPoses) {
  const Town& town = test_town();
  const Scene& scene = test_scene();
  LidarConfig config;
  config.range_noise_m = 0.0;  // exact: every point must be on a surface
  const std::vector<ActorState> no_actors;
  std::map<size_t, std::array<int, 2>> points_per_box;  // returns on each building or wall, from each pose
  for (int pose = 0; pose < 2; ++pose) {
    const RigidTransform sensor = sensor_pose(scene.ego_pose(pose == 0 ? 2.0 : 8.0));
    Rng rng(static_cast<uint64_t>(pose));
    const LidarSweep sweep = cast_sweep(town, no_actors, sensor, config, rng);
    int ground = 0, on_box = 0;
    for (const Eigen::Vector3d& p : global_points(sweep, sensor)) {
      if (std::abs(p.z()) < 1e-3) {
        ++ground;
        continue;
      }
      double best = 1e9;
      size_t best_box = 0;
      for (size_t b = 0; b < town.static_boxes().size(); ++b) {
        const Box& box = town.static_boxes()[b].box;
        if (std::hypot(p.x() - box.x, p.y() - box.y) > 0.5 * std::hypot(box.length, box.width) + 1.0) continue;
        const double d = distance_to_surface(box, p);
        if (d < best) best = d, best_box = b;
      }
      ASSERT_LT(best, 0.01) << "a return in mid-air at " << p.transpose();
      ++on_box;
      ++points_per_box[best_box][size_t(pose)];
    }
    EXPECT_GT(ground, 10000);
    EXPECT_GT(on_box, 1000);
  }
  // A building seen from both poses: both sweeps put its faces at the same place, so all the
  // points of both lie on its surface (checked above) and it has many points in each.
  int shared = 0;
  for (const auto& [box, counts] : points_per_box) shared += counts[0] > 50 && counts[1] > 50;
  EXPECT_GT(shared, 3);
}

TEST(SynthLidar, SweepsCastInParallelMatchSequentialOnes) {
  const Town& town = test_town();
  const Scene& scene = test_scene();
  const LidarConfig config;
  std::array<LidarSweep, 2> parallel, sequential;
  std::array<std::vector<ActorState>, 2> actors = {scene.actors(1.0), scene.actors(1.05)};
  auto cast = [&](int k, LidarSweep& out) {
    Rng rng(100 + uint64_t(k));
    out = cast_sweep(town, actors[size_t(k)], sensor_pose(scene.ego_pose(k == 0 ? 1.0 : 1.05)), config, rng);
  };
  std::thread first(cast, 0, std::ref(parallel[0])), second(cast, 1, std::ref(parallel[1]));
  first.join();
  second.join();
  cast(0, sequential[0]);
  cast(1, sequential[1]);
  for (int k = 0; k < 2; ++k) {
    EXPECT_EQ(parallel[size_t(k)].points, sequential[size_t(k)].points);
    EXPECT_EQ(parallel[size_t(k)].actor_hits, sequential[size_t(k)].actor_hits);
  }
}
