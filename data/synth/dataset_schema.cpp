// The fixed parts of the synthetic dataset's tables; see dataset_schema.h.
#include "data/synth/dataset_schema.h"

#include <cmath>
#include <cstdio>

namespace pnp::synth::detail {

uint64_t splitmix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// A 32-hex token, unique per (seed, table tag, index).
std::string make_token(uint64_t seed, uint64_t tag, uint64_t index) {
  const uint64_t a = splitmix(seed ^ splitmix(tag * 0x100000001b3ULL ^ index));
  const uint64_t b = splitmix(a ^ 0x5851f42d4c957f2dULL ^ index);
  char buf[33];
  std::snprintf(buf, sizeof buf, "%016llx%016llx", (unsigned long long)a, (unsigned long long)b);
  return buf;
}

const std::vector<std::pair<std::string, std::string>>& categories() {
  static const std::vector<std::pair<std::string, std::string>> c = {
      {"human.pedestrian.adult", "Adult subcategory."},
      {"human.pedestrian.child", "Child subcategory."},
      {"human.pedestrian.wheelchair", "Wheelchairs."},
      {"human.pedestrian.stroller", "Strollers."},
      {"human.pedestrian.personal_mobility", "Small electric or self-propelled vehicles."},
      {"human.pedestrian.police_officer", "Police officer."},
      {"human.pedestrian.construction_worker", "Construction worker."},
      {"animal", "All animals."},
      {"vehicle.car", "Vehicle designed primarily for personal use."},
      {"vehicle.motorcycle", "Gasoline or electric powered 2-wheeled vehicle."},
      {"vehicle.bicycle", "Human or electric powered 2-wheeled vehicle."},
      {"vehicle.bus.bendy", "Bendy bus subcategory."},
      {"vehicle.bus.rigid", "Rigid bus subcategory."},
      {"vehicle.truck", "Vehicles primarily designed to haul cargo."},
      {"vehicle.construction", "Vehicles primarily designed for construction."},
      {"vehicle.emergency.ambulance", "All types of ambulances."},
      {"vehicle.emergency.police", "All types of police vehicles."},
      {"vehicle.trailer", "Any vehicle trailer."},
      {"movable_object.barrier", "Temporary road barrier."},
      {"movable_object.trafficcone", "All types of traffic cone."},
      {"movable_object.pushable_pullable", "Objects that a pedestrian may push or pull."},
      {"movable_object.debris", "Movable object that is left on the driveable surface."},
      {"static_object.bicycle_rack", "Area or device intended to park or secure the bicycles."}};
  return c;
}

const std::vector<std::pair<std::string, std::string>>& attributes() {
  static const std::vector<std::pair<std::string, std::string>> a = {
      {"vehicle.moving", "Vehicle is moving."},
      {"vehicle.stopped", "Vehicle, with a driver/rider in/on it, is currently stationary but has an intent to move."},
      {"vehicle.parked", "Vehicle is stationary (usually for longer duration) with no immediate intent to move."},
      {"cycle.with_rider", "There is a rider on the bicycle or motorcycle."},
      {"cycle.without_rider", "There is NO rider on the bicycle or motorcycle."},
      {"pedestrian.sitting_lying_down", "The human is sitting or lying down."},
      {"pedestrian.standing", "The human is standing."},
      {"pedestrian.moving", "The human is moving."}};
  return a;
}

const std::vector<SensorSpec>& sensor_suite() {
  static const std::vector<SensorSpec> s = {{"LIDAR_TOP", "lidar", 20, {0.943713, 0.0, 1.84023}, -M_PI / 2},
                                            {"CAM_FRONT", "camera", 12, {1.70, 0.0, 1.51}, 0},
                                            {"CAM_FRONT_RIGHT", "camera", 12, {1.55, -0.49, 1.50}, -0.96},
                                            {"CAM_FRONT_LEFT", "camera", 12, {1.52, 0.49, 1.51}, 0.96},
                                            {"CAM_BACK", "camera", 12, {0.03, 0.0, 1.57}, M_PI},
                                            {"CAM_BACK_LEFT", "camera", 12, {1.04, 0.48, 1.56}, 1.92},
                                            {"CAM_BACK_RIGHT", "camera", 12, {1.04, -0.48, 1.56}, -1.92},
                                            {"RADAR_FRONT", "radar", 13, {3.41, 0.0, 0.5}, 0},
                                            {"RADAR_FRONT_LEFT", "radar", 13, {2.42, 0.80, 0.5}, 1.54},
                                            {"RADAR_FRONT_RIGHT", "radar", 13, {2.42, -0.80, 0.5}, -1.54},
                                            {"RADAR_BACK_LEFT", "radar", 13, {-0.56, 0.63, 0.5}, 3.05},
                                            {"RADAR_BACK_RIGHT", "radar", 13, {-0.56, -0.63, 0.5}, -3.05}};
  return s;
}

std::string visibility_token(double visible_fraction) {
  if (visible_fraction < 0.4) return "1";
  if (visible_fraction < 0.6) return "2";
  if (visible_fraction < 0.8) return "3";
  return "4";
}

uint64_t scene_seed(uint64_t seed, int scene) { return splitmix(seed * 0x9e3779b97f4a7c15ULL + uint64_t(scene) * 2 + 1); }
uint64_t town_seed(uint64_t seed, int town) { return splitmix(seed * 0xc2b2ae3d27d4eb4fULL + uint64_t(town) * 2 + 2); }

}  // namespace pnp::synth::detail
