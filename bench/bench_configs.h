// The two configs the model benchmarks run at, read from configs/ so their grids and widths are
// the real ones, with random occupancy of a real frame's cell count:
//   0: configs/synthetic_pnpnet.json (400 x 400 x 160 grid at 0.25 x 0.25 x 0.5 m, widths 32/32/64 and 64)
//   1: configs/nuscenes_det.json     (640 x 640 x 320 grid, the paper's widths 32/64/128 and 128)
#pragma once

#include <cstdint>

#include "data/voxelize.h"
#include "train/config.h"

namespace pnp::bench {

struct BenchConfig {
  RunConfig rc;
  int64_t cells = 0;  // occupied cells of a real frame at this grid (measured, see bench_configs.cpp)
  OccupiedVoxels voxels;
};

// Built on first use.
const BenchConfig& bench_config(int which);

// `cells` distinct random cells of the grid (sorted, as voxelize gives them).
OccupiedVoxels random_occupancy(const VoxelGridConfig& grid, int64_t cells, uint64_t seed);

}  // namespace pnp::bench
