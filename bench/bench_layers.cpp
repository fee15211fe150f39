// Layers at PnPNet's sizes, forward + backward, float:
//   LSTM(128 -> 128), T = 16, batch 50 (a trajectory feature over 50 tracks)
//   MLP 256-128-128-1 on 2500 rows (the affinity MLP over 50 detections x 50 tracks)
//   GroupNorm(32 groups) and BatchNorm2d on [1, 128, 160, 160]
#include <benchmark/benchmark.h>

#include "autograd/autograd.h"
#include "layers/linear.h"
#include "layers/lstm.h"
#include "layers/norm.h"

using namespace pnp;

static void BM_LSTMForwardBackward(benchmark::State& state) {
  Rng rng(1);
  LSTM<float> lstm(LSTMOptions(128, 128), &rng);
  Var<float> x = Var<float>::parameter(Tensor<float>::normal({50, 16, 128}, rng));
  const Var<float> g(Tensor<float>::normal({50, 16, 128}, rng));
  for (auto _ : state) {
    LSTMOutput<float> out = lstm.forward(x);
    sum(out.outputs * g).backward();
    lstm.zero_grad();
    x.zero_grad();
  }
}
BENCHMARK(BM_LSTMForwardBackward)->Unit(benchmark::kMillisecond)->UseRealTime();

static void BM_MLPForwardBackward(benchmark::State& state) {
  Rng rng(2);
  MLP<float> mlp(MLPOptions({256, 128, 128, 1}), &rng);
  Var<float> x = Var<float>::parameter(Tensor<float>::normal({2500, 256}, rng));
  for (auto _ : state) {
    sum(mlp(x)).backward();
    mlp.zero_grad();
    x.zero_grad();
  }
}
BENCHMARK(BM_MLPForwardBackward)->Unit(benchmark::kMillisecond)->UseRealTime();

static void BM_NormForwardBackward(benchmark::State& state) {
  const bool group = state.range(0) == 1;
  Rng rng(3);
  std::unique_ptr<Layer<float>> norm;
  if (group)
    norm = std::make_unique<GroupNorm<float>>(GroupNormOptions(32, 128));
  else
    norm = std::make_unique<BatchNorm2d<float>>(BatchNormOptions(128));
  Var<float> x = Var<float>::parameter(Tensor<float>::normal({1, 128, 160, 160}, rng));
  const Tensor<float> g = Tensor<float>::normal({1, 128, 160, 160}, rng);
  for (auto _ : state) {
    norm->forward(x).backward(g);
    norm->zero_grad();
    x.zero_grad();
  }
  state.SetLabel(group ? "GroupNorm(32, 128)" : "BatchNorm2d(128)");
}
BENCHMARK(BM_NormForwardBackward)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();
