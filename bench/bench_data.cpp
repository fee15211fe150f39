// Data preparation: BEV voxelization of a 10-sweep cloud at the paper's nuScenes resolution
// (640 x 640 x 32 x 10). Args: points per sweep. The cost grows with the points, not the grid.
#include <benchmark/benchmark.h>

#include "autograd/rng.h"
#include "data/voxelize.h"

using namespace pnp;

static void BM_VoxelizeTenSweeps(benchmark::State& state) {
  const int64_t per_sweep = state.range(0), n = per_sweep * 10;
  Rng rng(1);
  Tensor<float> pts = Tensor<float>::empty({n, 5});
  IndexTensor sweep = IndexTensor::empty({n});
  for (int64_t i = 0; i < n; ++i) {
    pts[i * 5] = float(rng.uniform(-60, 60)), pts[i * 5 + 1] = float(rng.uniform(-60, 60));
    pts[i * 5 + 2] = float(rng.uniform(-3, 5)), pts[i * 5 + 3] = 0, pts[i * 5 + 4] = 0;
    sweep[i] = i / per_sweep;
  }
  const VoxelGridConfig config;
  for (auto _ : state) benchmark::DoNotOptimize(voxelize(pts, sweep, config).cells.data());
  state.SetItemsProcessed(int64_t(state.iterations()) * n);
}
BENCHMARK(BM_VoxelizeTenSweeps)->Arg(35000)->Arg(3500)->Unit(benchmark::kMillisecond);
