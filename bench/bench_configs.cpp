// The benchmarks' configs; see bench_configs.h.
#include "bench/bench_configs.h"

#include <algorithm>
#include <vector>

#include "autograd/rng.h"

namespace pnp::bench {

OccupiedVoxels random_occupancy(const VoxelGridConfig& grid, int64_t cells, uint64_t seed) {
  Rng rng(seed);
  const int64_t total = grid.channels() * grid.rows() * grid.columns();
  std::vector<int64_t> idx;
  for (int64_t k = 0; k < cells; ++k) idx.push_back(rng.randint(0, total));
  std::sort(idx.begin(), idx.end());
  idx.erase(std::unique(idx.begin(), idx.end()), idx.end());
  OccupiedVoxels v;
  v.channels = grid.channels(), v.rows = grid.rows(), v.columns = grid.columns();
  v.cells = IndexTensor::from_data({int64_t(idx.size())}, idx);  // [K]
  return v;
}

const BenchConfig& bench_config(int which) {
  static BenchConfig configs[2];
  static bool ready[2] = {false, false};
  if (!ready[which]) {
    BenchConfig& c = configs[which];
    const std::string path = std::string(PNP_SOURCE_DIR) + (which == 0 ? "/configs/synthetic_pnpnet.json" : "/configs/nuscenes_det.json");
    c.rc = run_config(load_config(path), path);
    // Cells of a real frame: `pnp_data loader --dataroot datasets/synth --version v1.0-synth --split synth_train
    // --voxel-size 0.25 0.25 0.5`: 76.8k over 80 frames of synth_train; for nuScenes ~130k in a
    // 10-sweep frame at the default grid.
    c.cells = which == 0 ? 77000 : 130000;
    c.voxels = random_occupancy(c.rc.voxel_grid(), c.cells, 3);
    ready[which] = true;
  }
  return configs[which];
}

}  // namespace pnp::bench
