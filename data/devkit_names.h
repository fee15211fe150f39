// The nuScenes devkit's (1.2.0) class and attribute vocabulary and its per-class evaluation
// ranges, which results files and metrics must conform to:
//   detection names   car, truck, bus, trailer, construction_vehicle, pedestrian, motorcycle,
//                     bicycle, traffic_cone, barrier (eval/detection/constants.py DETECTION_NAMES)
//   tracking names    bicycle, bus, car, motorcycle, pedestrian, trailer, truck
//                     (configs/tracking_nips_2019.json tracking_names)
//   attribute names   pedestrian.{moving, sitting_lying_down, standing}, cycle.{with, without}_rider,
//                     vehicle.{moving, parked, stopped} (ATTRIBUTE_NAMES)
//   class ranges      car, truck, bus, trailer, construction_vehicle 50 m; pedestrian, motorcycle,
//                     bicycle 40 m; traffic_cone, barrier 30 m (detection_cvpr_2019.json; the
//                     tracking config has the same ranges for its classes)
#pragma once

#include <string>
#include <vector>

namespace pnp {

// Detection / tracking class of a nuScenes category, as the devkit maps them ("vehicle.car" ->
// "car", "human.pedestrian.adult" -> "pedestrian", ...); "" for categories it ignores.
std::string detection_name(const std::string& category);

const std::vector<std::string>& detection_names();
const std::vector<std::string>& tracking_names();
const std::vector<std::string>& attribute_names();
bool is_detection_name(const std::string& name);
bool is_tracking_name(const std::string& name);
bool is_attribute_name(const std::string& name);

// The devkit's evaluation range of a detection class (metres from the ego, on x-y); throws for
// a name it does not know.
double class_range_m(const std::string& detection_name);

// The known names joined by ", " (for error messages).
std::string joined(const std::vector<std::string>& names);

}  // namespace pnp
