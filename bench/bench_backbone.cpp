// The detection backbone (Appendix A) forward, and forward + backward, at two configs:
//   Arg 0: configs/synthetic_det.json's widths (32/32/64 and 64) on a 320 x 320 x 160 grid (80 m at 0.25 m)
//   Arg 1: configs/nuscenes_det.json   (640 x 640 grid, 320 channels, widths 32/64/128 and 128)
// on random occupancy with the cell count of a real frame (116k cells in a synthetic frame at the
// default grid; ~130k in a 10-sweep nuScenes frame). scripts/bench_vs_torch.py runs the same
// network in PyTorch on the dense grid. BM_BackboneAfterFirst*: the same network without its first
// (sparse input) layer, from a dense input of that layer's output shape.
#include <benchmark/benchmark.h>

#include <algorithm>

#include "autograd/autograd.h"
#include "pnpnet/backbone.h"

using namespace pnp;

namespace {

struct Setup {
  BackboneConfig config;
  OccupiedVoxels voxels;
};

const Setup& setup(int which) {
  static Setup cases[2];
  static bool ready[2] = {false, false};
  if (!ready[which]) {
    Setup& s = cases[which];
    const int64_t side = which == 0 ? 320 : 640, channels = which == 0 ? 160 : 320, cells = which == 0 ? 116000 : 130000;
    s.config.input_channels = channels;
    if (which == 0) {
      s.config.stem_channels = {32, 32};
      s.config.scale_channels = {64, 64, 64};
      s.config.output_channels = 64;
    }
    Rng rng(3);
    std::vector<int64_t> idx;
    for (int64_t k = 0; k < cells; ++k) idx.push_back(rng.randint(0, channels * side * side));
    std::sort(idx.begin(), idx.end());
    idx.erase(std::unique(idx.begin(), idx.end()), idx.end());
    s.voxels.channels = channels, s.voxels.rows = side, s.voxels.columns = side;
    s.voxels.cells = IndexTensor::from_data({int64_t(idx.size())}, idx);
    ready[which] = true;
  }
  return cases[which];
}

void run(benchmark::State& state, bool backward) {
  const Setup& s = setup(int(state.range(0)));
  Rng rng(1);
  Backbone<float> net(s.config, rng);
  for (auto _ : state) {
    if (backward) {
      sum(net.forward(s.voxels)).backward();
      for (auto* p : net.parameters()) p->zero_grad();
    } else {
      NoGradGuard no_grad;
      benchmark::DoNotOptimize(net.forward(s.voxels).value().data());
    }
  }
  state.counters["cells"] = double(s.voxels.cells.numel());
}

// The network after its first layer (the sparse input convolution), on a random dense input of
// that layer's output shape: what the sparse layer's advantage leaves.
void run_after_first(benchmark::State& state, bool backward) {
  const Setup& s = setup(int(state.range(0)));
  Rng rng(1);
  Backbone<float> net(s.config, rng);
  const Var<float> first(Tensor<float>::normal({1, s.config.stem_channels[0], s.voxels.rows / 2, s.voxels.columns / 2}, rng));
  for (auto _ : state) {
    if (backward) {
      sum(net.after_first(first)).backward();
      for (auto* p : net.parameters()) p->zero_grad();
    } else {
      NoGradGuard no_grad;
      benchmark::DoNotOptimize(net.after_first(first).value().data());
    }
  }
}

}  // namespace

static void BM_BackboneAfterFirstForward(benchmark::State& s) { run_after_first(s, false); }
static void BM_BackboneAfterFirstForwardBackward(benchmark::State& s) { run_after_first(s, true); }
BENCHMARK(BM_BackboneAfterFirstForward)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_BackboneAfterFirstForwardBackward)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
static void BM_BackboneForward(benchmark::State& s) { run(s, false); }
static void BM_BackboneForwardBackward(benchmark::State& s) { run(s, true); }
BENCHMARK(BM_BackboneForward)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_BackboneForwardBackward)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
