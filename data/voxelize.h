// BEV occupancy voxels. Points (in the ego frame of the frame being built, with the index of the
// sweep each came from) fall into a grid over [x_min, x_max) x [y_min, y_max) x [z_min, z_max);
// the height bins of every sweep are stacked as channels:
//   column = floor((x - x_min) / voxel_x), row = floor((y - y_min) / voxel_y),
//   channel = sweep * height_bins + floor((z - z_min) / voxel_z)
// (column and row are the u and v of bilinear_sample). Points outside the range are dropped.
// The result is the sorted list of unique occupied cells, so its cost grows with the points,
// not with the grid (640 x 640 x 320 for the paper's nuScenes config).
#pragma once

#include <vector>

#include "autograd/tensor.h"

namespace pnp {

struct VoxelGridConfig {
  double x_min = -50, x_max = 50, y_min = -50, y_max = 50, z_min = -3, z_max = 5;
  double voxel_x = 0.15625, voxel_y = 0.15625, voxel_z = 0.25;
  int64_t sweeps = 10;
  int64_t columns() const;                                     // 640 for the defaults
  int64_t rows() const;                                        // 640
  int64_t height_bins() const;                                 // 32
  int64_t channels() const { return height_bins() * sweeps; }  // 320
  void validate() const;                                       // throws naming the bad field
};

struct OccupiedVoxels {
  IndexTensor cells;  // [K] sorted unique flat indices channel * rows * columns + row * columns + column
  int64_t channels = 0, rows = 0, columns = 0;
  // The dense [channels, rows, columns] occupancy (0 / 1), for tests and small grids.
  Tensor<float> dense() const;
};

// points [N, >= 3] (x, y, z, ...), sweep [N] (0 = the current sweep); both as produced by the
// multi-sweep loader. A sweep index outside [0, sweeps) is an error.
OccupiedVoxels voxelize(const Tensor<float>& points, const IndexTensor& sweep, const VoxelGridConfig& config);

}  // namespace pnp
