// .pcd.bin reading (on the real nuScenes sweep in ../shared/data when present), bad files,
// close-point removal and rigid transforms.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include "autograd/error.h"
#include "data/pointcloud.h"

using namespace pnp;
namespace fs = std::filesystem;

namespace {

const std::string kRealSweep =
    std::string(PNP_SHARED_DATA_DIR) + "/nuscenes-real/n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin";

std::string write_temp(const std::string& name, const std::vector<float>& values, size_t extra_bytes = 0) {
  const fs::path path = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()) + ".pcd.bin");
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(values.data()), std::streamsize(values.size() * sizeof(float)));
  for (size_t i = 0; i < extra_bytes; ++i) out.put('\0');
  return path.string();
}

void expect_error(const std::function<void()>& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "expected an error containing " << needle;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

}  // namespace

TEST(PointCloud, RealNuScenesSweepHasItsDocumentedFacts) {
  if (!fs::exists(kRealSweep))
    GTEST_SKIP() << "the real nuScenes sweep is not here (" << kRealSweep
                 << "): it ships in the project's shared/ folder beside the clone, not in the repository";
  const PointCloud cloud = read_pcd_bin(kRealSweep);
  ASSERT_EQ(cloud.size(), 34688);
  float lo[5], hi[5];
  for (int c = 0; c < 5; ++c) lo[c] = hi[c] = cloud.points[c];
  std::set<int> rings;
  int64_t close = 0;
  for (int64_t i = 0; i < cloud.size(); ++i) {
    const float* p = cloud.points.data() + i * 5;
    for (int c = 0; c < 5; ++c) lo[c] = std::min(lo[c], p[c]), hi[c] = std::max(hi[c], p[c]);
    rings.insert(int(p[4]));
    if (std::hypot(double(p[0]), double(p[1])) < 1.0) ++close;
  }
  EXPECT_NEAR(lo[0], -58.00, 0.005);
  EXPECT_NEAR(hi[0], 96.85, 0.005);
  EXPECT_NEAR(lo[1], -96.29, 0.005);
  EXPECT_NEAR(hi[1], 98.59, 0.005);
  EXPECT_NEAR(lo[2], -3.42, 0.005);
  EXPECT_NEAR(hi[2], 19.03, 0.005);
  EXPECT_GE(lo[3], 0.0f);
  EXPECT_LE(hi[3], 255.0f);
  EXPECT_EQ(rings.size(), 32u);
  EXPECT_EQ(*rings.begin(), 0);
  EXPECT_EQ(*rings.rbegin(), 31);
  EXPECT_EQ(close, 8220);
  EXPECT_EQ(remove_close(cloud, 1.0).size(), 34688 - 8220);
}

TEST(PointCloud, BadFilesAreClearErrors) {
  expect_error([] { read_pcd_bin("/nonexistent/x.pcd.bin"); }, "/nonexistent/x.pcd.bin");
  const std::string truncated = write_temp("truncated", {1, 2, 3, 4, 5}, 3);
  expect_error([&] { read_pcd_bin(truncated); }, "not a multiple of 20");
  const std::string nan = write_temp("nan", {1, 2, 3, 4, 5, 1, std::nanf(""), 3, 4, 5});
  expect_error([&] { read_pcd_bin(nan); }, "point 1 has a non-finite value in column 1");
  const std::string good = write_temp("good", {1, 2, 3, 4, 5, 0.1f, 0.2f, 0.3f, 7, 8});
  const PointCloud cloud = read_pcd_bin(good);
  ASSERT_EQ(cloud.size(), 2);
  EXPECT_EQ(cloud.points.at({1, 3}), 7.0f);
  EXPECT_EQ(remove_close(cloud, 1.0).size(), 1);  // the second point is 0.22 m from the sensor
  for (const auto& p : {truncated, nan, good}) fs::remove(p);
}

TEST(RigidTransform, PosesComposeAndInvert) {
  // 90 degrees about z, then a shift: (1, 0, 0) -> (0, 1, 0) + t.
  const double s = std::sqrt(0.5);
  const RigidTransform a = RigidTransform::from_pose({10, 20, 1}, {s, 0, 0, s});
  const Eigen::Vector3d p = a.apply({1, 0, 0});
  EXPECT_NEAR(p.x(), 10, 1e-12);
  EXPECT_NEAR(p.y(), 21, 1e-12);
  EXPECT_NEAR(p.z(), 1, 1e-12);
  EXPECT_NEAR(a.yaw(), M_PI / 2, 1e-12);
  const Eigen::Vector3d back = a.inverse().apply(p);
  EXPECT_NEAR((back - Eigen::Vector3d(1, 0, 0)).norm(), 0, 1e-12);
  const RigidTransform b = RigidTransform::from_pose({-3, 0.5, 0}, {std::cos(0.2), 0, 0, std::sin(0.2)});
  const Eigen::Vector3d q(0.3, -2, 4);
  EXPECT_NEAR(((a * b).apply(q) - a.apply(b.apply(q))).norm(), 0, 1e-12);
  EXPECT_NEAR((a * b).yaw(), M_PI / 2 + 0.4, 1e-12);
  EXPECT_THROW(RigidTransform::from_pose({0, 0, 0}, {0, 0, 0, 0}), Error);
  // sensor -> global -> sensor is the identity on a cloud (float rounding aside).
  PointCloud cloud{Tensor<float>::from_data({2, 5}, {1, 2, 3, 9, 4, -5, 0.5f, 1, 7, 30})};
  const Tensor<float> original = cloud.points.clone();
  (a * b).apply_to(cloud);
  EXPECT_NE(cloud.points[0], original[0]);
  (a * b).inverse().apply_to(cloud);
  for (int64_t i = 0; i < 10; ++i) EXPECT_NEAR(cloud.points[i], original[i], 1e-4) << i;
  EXPECT_EQ(cloud.points[3], 9.0f);  // intensity untouched
}
