// Point clouds and rigid transforms; see pointcloud.h.
#include "data/pointcloud.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <vector>

#include "autograd/error.h"

namespace pnp {

PointCloud read_pcd_bin(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  PNP_CHECK(in, "read_pcd_bin: cannot open ", path, " (missing file? check the dataroot and the sample_data filename)");
  const std::streamoff bytes = in.tellg();
  PNP_CHECK(bytes >= 0 && bytes % 20 == 0, "read_pcd_bin: ", path, " has ", bytes,
            " bytes, not a multiple of 20 (5 float32 per point): the file is truncated or not a LiDAR .pcd.bin");
  const int64_t n = int64_t(bytes / 20);
  PointCloud cloud{Tensor<float>::empty({n, 5})};
  in.seekg(0);
  static_assert(sizeof(float) == 4, "float32 expected");
  if (n > 0) in.read(reinterpret_cast<char*>(cloud.points.data()), std::streamsize(bytes));
  PNP_CHECK(in.good() || (n == 0), "read_pcd_bin: reading ", path, " failed after ", in.gcount(), " of ", bytes, " bytes");
  // The format is little-endian; so is every machine we build for (x86-64, aarch64).
  const float* p = cloud.points.data();
  for (int64_t i = 0; i < n * 5; ++i)
    PNP_CHECK(std::isfinite(p[i]), "read_pcd_bin: ", path, ": point ", i / 5, " has a non-finite value in column ", i % 5);
  return cloud;
}

PointCloud remove_close(const PointCloud& cloud, double radius) {
  const int64_t n = cloud.size();
  const float* p = cloud.points.data();
  const double r2 = radius * radius;
  std::vector<int64_t> keep;
  keep.reserve(size_t(n));
  for (int64_t i = 0; i < n; ++i) {
    const double x = p[i * 5], y = p[i * 5 + 1];
    if (x * x + y * y >= r2) keep.push_back(i);
  }
  PointCloud out{Tensor<float>::empty({int64_t(keep.size()), 5})};
  for (size_t k = 0; k < keep.size(); ++k) std::memcpy(out.points.data() + k * 5, p + keep[k] * 5, 5 * sizeof(float));
  return out;
}

RigidTransform RigidTransform::from_pose(const std::array<double, 3>& translation, const std::array<double, 4>& q) {
  const double norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  PNP_CHECK(norm > 0.5 && norm < 1.5, "RigidTransform: rotation quaternion [w, x, y, z] = [", q[0], ", ", q[1], ", ", q[2], ", ", q[3],
            "] is far from unit length");
  RigidTransform t;
  t.rotation = Eigen::Quaterniond(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix();
  t.translation = Eigen::Vector3d(translation[0], translation[1], translation[2]);
  return t;
}

RigidTransform RigidTransform::inverse() const {
  RigidTransform inv;
  inv.rotation = rotation.transpose();
  inv.translation = -(inv.rotation * translation);
  return inv;
}

RigidTransform RigidTransform::operator*(const RigidTransform& other) const {
  RigidTransform out;
  out.rotation = rotation * other.rotation;
  out.translation = rotation * other.translation + translation;
  return out;
}

void RigidTransform::apply_to(PointCloud& cloud) const {
  float* p = cloud.points.data();
  const int64_t n = cloud.size();
  for (int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d v = apply(Eigen::Vector3d(p[i * 5], p[i * 5 + 1], p[i * 5 + 2]));
    p[i * 5] = float(v.x()), p[i * 5 + 1] = float(v.y()), p[i * 5 + 2] = float(v.z());
  }
}

double RigidTransform::yaw() const { return std::atan2(rotation(1, 0), rotation(0, 0)); }

}  // namespace pnp
