// Random occupied-voxel inputs for the model tests (backbone, sparse input, the whole loop).
#pragma once

#include <vector>

#include "autograd/rng.h"
#include "data/voxelize.h"

namespace pnp::testing {

// About `fraction` of a [C, H, W] grid occupied, at random.
inline OccupiedVoxels random_voxels(int64_t c, int64_t h, int64_t w, double fraction, uint64_t seed) {
  Rng rng(seed);
  std::vector<int64_t> cells;
  for (int64_t i = 0; i < c * h * w; ++i)
    if (rng.uniform() < fraction) cells.push_back(i);
  OccupiedVoxels v;
  v.channels = c, v.rows = h, v.columns = w;
  v.cells = IndexTensor::from_data({int64_t(cells.size())}, cells);
  return v;
}

}  // namespace pnp::testing
