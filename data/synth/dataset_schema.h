// Internal to data/synth/: the fixed parts of the synthetic dataset's nuScenes tables (see
// dataset_writer.h): tokens, nuScenes' categories and attributes, visibility tokens, the sensor
// suite, and the seeds of the towns and scenes.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace pnp::synth::detail {

uint64_t splitmix(uint64_t x);

// A 32-hex token, unique per (seed, table tag, index).
std::string make_token(uint64_t seed, uint64_t tag, uint64_t index);

inline std::array<double, 4> yaw_quaternion(double yaw) { return {std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)}; }

// nuScenes' categories and attributes: (name, description), in the devkit's order.
const std::vector<std::pair<std::string, std::string>>& categories();
const std::vector<std::pair<std::string, std::string>>& attributes();

// The sensors: LIDAR_TOP always; cameras and radars only in metadata-only mode.
struct SensorSpec {
  std::string channel, modality;
  double rate_hz;
  std::array<double, 3> translation;
  double yaw;
};

const std::vector<SensorSpec>& sensor_suite();

// The visibility token ("1" .. "4": v0-40 .. v80-100) of a visible fraction.
std::string visibility_token(double visible_fraction);

uint64_t scene_seed(uint64_t seed, int scene);
uint64_t town_seed(uint64_t seed, int town);

}  // namespace pnp::synth::detail
