// BEV occupancy voxels: hand-placed points land in the cells the formula gives, range edges,
// sweeps stack as channels, duplicates merge, the dense view agrees, and the real sweep
// voxelizes at the paper's nuScenes resolution.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "autograd/error.h"
#include "autograd/rng.h"
#include "data/pointcloud.h"
#include "data/voxelize.h"

using namespace pnp;

TEST(Voxelize, PaperConfigSizes) {
  VoxelGridConfig c;
  EXPECT_EQ(c.columns(), 640);
  EXPECT_EQ(c.rows(), 640);
  EXPECT_EQ(c.height_bins(), 32);
  EXPECT_EQ(c.channels(), 320);
  VoxelGridConfig bad;
  bad.voxel_x = 0.3;  // 100 m is not a whole number of 0.3 m voxels
  EXPECT_THROW(bad.validate(), Error);
}

TEST(Voxelize, HandPlacedPoints) {
  VoxelGridConfig c;
  c.x_min = 0, c.x_max = 4, c.y_min = -2, c.y_max = 2, c.z_min = 0, c.z_max = 2;
  c.voxel_x = c.voxel_y = 1, c.voxel_z = 1, c.sweeps = 2;
  // x, y, z, intensity
  const Tensor<float> pts = Tensor<float>::from_data({7, 4}, {0.0f,  -2.0f, 0.0f,  1,    // the lower corner: cell (0, 0, 0)
                                                              3.99f, 1.99f, 1.99f, 1,    // the far corner: channel 1, row 3, column 3
                                                              4.0f,  0.0f,  0.0f,  1,    // x_max is outside
                                                              1.5f,  0.5f,  0.5f,  1,    // row 2, column 1, bin 0
                                                              1.6f,  0.6f,  0.4f,  1,    // same cell: merges
                                                              1.5f,  0.5f,  0.5f,  1,    // same cell in sweep 1: channel 2
                                                              1.0f,  0.0f,  -0.1f, 1});  // below z_min: outside
  const IndexTensor sweep = IndexTensor::from_data({7}, {0, 0, 0, 0, 0, 1, 0});
  const OccupiedVoxels v = voxelize(pts, sweep, c);
  ASSERT_EQ(v.channels, 4);
  auto flat = [&](int64_t ch, int64_t row, int64_t col) { return (ch * v.rows + row) * v.columns + col; };
  EXPECT_EQ(v.cells.to_vector(), (std::vector<int64_t>{flat(0, 0, 0), flat(0, 2, 1), flat(1, 3, 3), flat(2, 2, 1)}));
  const Tensor<float> dense = v.dense();
  EXPECT_EQ(dense.array().sum(), 4.0f);
  EXPECT_EQ(dense.at({2, 2, 1}), 1.0f);
  EXPECT_THROW(voxelize(pts, IndexTensor::from_data({7}, {0, 0, 0, 0, 0, 2, 0}), c), Error);  // sweep 2 of 2
}

TEST(Voxelize, RealSweepAtPaperResolution) {
  const std::string path =
      std::string(PNP_SHARED_DATA_DIR) + "/nuscenes-real/n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "the real nuScenes sweep is not here (" << path << ")";
  const PointCloud cloud = remove_close(read_pcd_bin(path), 1.0);
  const IndexTensor sweep = IndexTensor::zeros({cloud.size()});
  VoxelGridConfig c;  // 640 x 640 x 32 x 10 sweeps; only sweep 0 is filled here
  const OccupiedVoxels v = voxelize(cloud.points, sweep, c);
  // Every occupied cell is in sweep 0's channels and holds at least one point; the points inside
  // the range outnumber the cells (several returns share a 0.156 m x 0.156 m x 0.25 m cell).
  ASSERT_GT(v.cells.numel(), 1000);
  EXPECT_LT(v.cells[v.cells.numel() - 1], 32 * 640 * 640);
  int64_t inside = 0;
  for (int64_t i = 0; i < cloud.size(); ++i) {
    const float* p = cloud.points.data() + i * 5;
    inside += p[0] >= -50 && p[0] < 50 && p[1] >= -50 && p[1] < 50 && p[2] >= -3 && p[2] < 5;
  }
  EXPECT_LE(v.cells.numel(), inside);
  std::printf("real sweep: %ld points in range -> %ld occupied voxels\n", long(inside), long(v.cells.numel()));
}

TEST(Voxelize, LargeCloudsGiveTheSortedUniqueCells) {
  // Above 4096 points the cells are radix-sorted: compare with std::sort on the same indices.
  Rng rng(4);
  const int64_t n = 60000;
  Tensor<float> points = Tensor<float>::empty({n, 3});
  IndexTensor sweep = IndexTensor::empty({n});
  for (int64_t i = 0; i < n; ++i) {
    points.data()[i * 3] = float(rng.uniform(-52, 52));
    points.data()[i * 3 + 1] = float(rng.uniform(-52, 52));
    points.data()[i * 3 + 2] = float(rng.uniform(-3.5, 5.5));
    sweep.data()[i] = rng.randint(0, 10);
  }
  const VoxelGridConfig c;
  const OccupiedVoxels v = voxelize(points, sweep, c);
  std::vector<int64_t> expected;
  for (int64_t i = 0; i < n; ++i) {
    const double x = points.data()[i * 3], y = points.data()[i * 3 + 1], z = points.data()[i * 3 + 2];
    if (x < c.x_min || x >= c.x_max || y < c.y_min || y >= c.y_max || z < c.z_min || z >= c.z_max) continue;
    const int64_t col = int64_t((x - c.x_min) / c.voxel_x), row = int64_t((y - c.y_min) / c.voxel_y),
                  bin = int64_t((z - c.z_min) / c.voxel_z);
    expected.push_back(((sweep.data()[i] * 32 + bin) * 640 + row) * 640 + col);
  }
  std::sort(expected.begin(), expected.end());
  expected.erase(std::unique(expected.begin(), expected.end()), expected.end());
  ASSERT_EQ(v.cells.numel(), int64_t(expected.size()));
  EXPECT_TRUE(std::equal(expected.begin(), expected.end(), v.cells.data()));
  EXPECT_GT(expected.size(), 40000u);
}
