// LiDAR point clouds in nuScenes' .pcd.bin format and the rigid transforms that move them
// between frames (sensor -> ego -> global). A .pcd.bin file is little-endian float32, 5 values a
// point: x, y, z (metres, sensor frame), intensity, ring index; its size must be a multiple of 20.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <string>

#include "autograd/tensor.h"

namespace pnp {

struct PointCloud {
  Tensor<float> points;  // [N, 5]: x, y, z, intensity, ring
  int64_t size() const { return points.defined() ? points.size(0) : 0; }
};

// Reads a .pcd.bin file. Throws naming the file when it is missing, when its size is not a
// multiple of 20 bytes (truncated or not a LiDAR file), or when a value is not finite.
PointCloud read_pcd_bin(const std::string& path);

// The points whose distance to the sensor in the xy plane is at least `radius` (nuScenes
// readers drop the returns from the ego vehicle's roof within 1 m).
PointCloud remove_close(const PointCloud& cloud, double radius);

// A rigid transform p -> R p + t, as nuScenes stores poses: translation [x, y, z] and rotation
// as a unit quaternion [w, x, y, z] (ego_pose, calibrated_sensor, annotation boxes).
struct RigidTransform {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  static RigidTransform from_pose(const std::array<double, 3>& translation, const std::array<double, 4>& quaternion_wxyz);
  RigidTransform inverse() const;
  // (a * b)(p) = a(b(p)): first b, then a.
  RigidTransform operator*(const RigidTransform& other) const;
  Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return rotation * p + translation; }
  // Moves x, y, z of every point in place; intensity and ring are left as they are.
  void apply_to(PointCloud& cloud) const;
  // Heading (yaw about z) of the rotation, radians.
  double yaw() const;
};

}  // namespace pnp
