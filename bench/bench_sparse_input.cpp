// The backbone's first convolution at the paper's nuScenes input (640 x 640 x 320 occupancy from
// 10 sweeps of 35k points; uniform random points almost never share a cell: ~350k occupied cells,
// a real 10-sweep nuScenes frame has fewer, ~130k): computed from the
// occupied cells (sparse_conv2d) against the dense convolution of the same grid. Forward and
// forward + weight gradient; Arg = output filters. Both with stride 2, kernel 3, padding 1.
#include <benchmark/benchmark.h>

#include "autograd/autograd.h"
#include "data/voxelize.h"
#include "pnpnet/sparse_input.h"

using namespace pnp;

namespace {

const OccupiedVoxels& nuscenes_voxels() {
  static const OccupiedVoxels v = [] {
    const int64_t per_sweep = 35000, n = per_sweep * 10;
    Rng rng(1);
    Tensor<float> pts = Tensor<float>::empty({n, 3});
    IndexTensor sweep = IndexTensor::empty({n});
    for (int64_t i = 0; i < n; ++i) {
      pts[i * 3] = float(rng.uniform(-50, 50)), pts[i * 3 + 1] = float(rng.uniform(-50, 50)), pts[i * 3 + 2] = float(rng.uniform(-3, 5));
      sweep[i] = i / per_sweep;
    }
    return voxelize(pts, sweep, VoxelGridConfig{});
  }();
  return v;
}

void run(benchmark::State& state, bool sparse, bool backward) {
  const OccupiedVoxels& v = nuscenes_voxels();
  const int64_t filters = state.range(0);
  Rng rng(2);
  Var<float> w = Var<float>::parameter(Tensor<float>::normal({filters, v.channels, 3, 3}, rng, 0, 0.01f));
  Var<float> b = Var<float>::parameter(Tensor<float>::zeros({filters}));
  const Conv2dOptions o = Conv2dOptions().set_stride(2).set_padding(1);
  Var<float> dense;
  if (!sparse) dense = Var<float>(v.dense().reshape({1, v.channels, v.rows, v.columns}));
  for (auto _ : state) {
    if (backward) {
      Var<float> y = sparse ? sparse_conv2d(v, w, b, o) : conv2d(dense, w, b, o);
      sum(y).backward();
      w.zero_grad();
      b.zero_grad();
    } else {
      NoGradGuard no_grad;  // before the call: a forward-only pass records nothing
      Var<float> y = sparse ? sparse_conv2d(v, w, b, o) : conv2d(dense, w, b, o);
      benchmark::DoNotOptimize(y.value().data());
    }
  }
  state.counters["cells"] = double(v.cells.numel());
}

}  // namespace

static void BM_SparseInputForward(benchmark::State& s) { run(s, true, false); }
static void BM_SparseInputForwardBackward(benchmark::State& s) { run(s, true, true); }
static void BM_DenseInputForward(benchmark::State& s) { run(s, false, false); }
static void BM_DenseInputForwardBackward(benchmark::State& s) { run(s, false, true); }
BENCHMARK(BM_SparseInputForward)->Arg(32)->Arg(64)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SparseInputForwardBackward)->Arg(32)->Arg(64)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DenseInputForward)->Arg(32)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_DenseInputForwardBackward)->Arg(32)->Unit(benchmark::kMillisecond)->Iterations(2);
