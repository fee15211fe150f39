// The devkit's class and attribute vocabulary; see devkit_names.h.
#include "data/devkit_names.h"

#include <algorithm>
#include <map>

#include "autograd/error.h"

namespace pnp {

std::string detection_name(const std::string& c) {
  if (c == "vehicle.car") return "car";
  if (c == "vehicle.truck") return "truck";
  if (c == "vehicle.bus.bendy" || c == "vehicle.bus.rigid") return "bus";
  if (c == "vehicle.trailer") return "trailer";
  if (c == "vehicle.construction") return "construction_vehicle";
  if (c == "human.pedestrian.adult" || c == "human.pedestrian.child" || c == "human.pedestrian.construction_worker" ||
      c == "human.pedestrian.police_officer")
    return "pedestrian";
  if (c == "vehicle.motorcycle") return "motorcycle";
  if (c == "vehicle.bicycle") return "bicycle";
  if (c == "movable_object.trafficcone") return "traffic_cone";
  if (c == "movable_object.barrier") return "barrier";
  return "";
}

const std::vector<std::string>& detection_names() {
  static const std::vector<std::string> names = {"car",        "truck",      "bus",     "trailer",      "construction_vehicle",
                                                 "pedestrian", "motorcycle", "bicycle", "traffic_cone", "barrier"};
  return names;
}

const std::vector<std::string>& tracking_names() {
  static const std::vector<std::string> names = {"bicycle", "bus", "car", "motorcycle", "pedestrian", "trailer", "truck"};
  return names;
}

const std::vector<std::string>& attribute_names() {
  static const std::vector<std::string> names = {"pedestrian.moving",   "pedestrian.sitting_lying_down",
                                                 "pedestrian.standing", "cycle.with_rider",
                                                 "cycle.without_rider", "vehicle.moving",
                                                 "vehicle.parked",      "vehicle.stopped"};
  return names;
}

namespace {
bool contains(const std::vector<std::string>& names, const std::string& name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}
}  // namespace

bool is_detection_name(const std::string& name) { return contains(detection_names(), name); }
bool is_tracking_name(const std::string& name) { return contains(tracking_names(), name); }
bool is_attribute_name(const std::string& name) { return contains(attribute_names(), name); }

double class_range_m(const std::string& name) {
  static const std::map<std::string, double> ranges = {
      {"car", 50},        {"truck", 50},      {"bus", 50},     {"trailer", 50},      {"construction_vehicle", 50},
      {"pedestrian", 40}, {"motorcycle", 40}, {"bicycle", 40}, {"traffic_cone", 30}, {"barrier", 30}};
  const auto it = ranges.find(name);
  PNP_CHECK(it != ranges.end(), "'", name, "' is not a nuScenes detection class (the devkit knows ", joined(detection_names()), ")");
  return it->second;
}

std::string joined(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

}  // namespace pnp
