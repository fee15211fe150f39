// The detection backbone (Appendix A) forward, and forward + backward, at the two configs of
// bench_configs.h (Arg 0: configs/synthetic_pnpnet.json's 400 x 400 x 160 grid and widths; Arg 1:
// configs/nuscenes_det.json's 640 x 640 x 320 grid and the paper's widths), on random occupancy
// with a real frame's cell count. scripts/bench_vs_torch.py runs the same network in PyTorch on
// the dense grid. BM_BackboneAfterFirst*: the same network without its first (sparse input)
// layer, from a dense input of that layer's output shape.
#include <benchmark/benchmark.h>

#include "autograd/autograd.h"
#include "bench/bench_configs.h"
#include "pnpnet/backbone.h"

using namespace pnp;

namespace {

struct Setup {
  BackboneConfig config;
  OccupiedVoxels voxels;
};

Setup setup(int which) {
  const bench::BenchConfig& b = bench::bench_config(which);
  return Setup{b.rc.backbone(), b.voxels};
}

void run(benchmark::State& state, bool backward) {
  const Setup s = setup(int(state.range(0)));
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
  const Setup s = setup(int(state.range(0)));
  Rng rng(1);
  Backbone<float> net(s.config, rng);
  const Var<float> first(Tensor<float>::normal({1, s.voxels.rows / 2, s.voxels.columns / 2, s.config.stem_channels[0]}, rng));  // NHWC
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
