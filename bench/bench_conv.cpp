// conv2d forward + backward (dX and dW), batch 1, float: the four shapes of the issue.
// Args: Cin, Cout, H (= W), stride. GFLOP/s counts 3 GEMM-equivalents (forward, dX, dW).
#include <benchmark/benchmark.h>

#include "autograd/autograd.h"

using namespace pnp;

static void BM_Conv3x3ForwardBackward(benchmark::State& state) {
  const int64_t cin = state.range(0), cout = state.range(1), hw = state.range(2), stride = state.range(3);
  Rng rng(1);
  Var<float> x = Var<float>::parameter(Tensor<float>::normal({1, cin, hw, hw}, rng));
  Var<float> w = Var<float>::parameter(Tensor<float>::normal({cout, cin, 3, 3}, rng, 0.0, 0.05));
  Var<float> b = Var<float>::parameter(Tensor<float>::zeros({cout}));
  Conv2dOptions opt;
  opt.set_stride(stride).set_padding(1);
  const int64_t ho = (hw + 2 - 3) / stride + 1;
  const Tensor<float> gy = Tensor<float>::normal({1, cout, ho, ho}, rng);
  for (auto _ : state) {
    Var<float> y = conv2d(x, w, b, opt);
    y.backward(gy);
    x.zero_grad();
    w.zero_grad();
    b.zero_grad();
  }
  const double flops = 3.0 * 2.0 * double(cout) * double(cin * 9) * double(ho * ho);
  state.counters["GFLOP"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Conv3x3ForwardBackward)
    ->Args({64, 128, 160, 2})
    ->Args({128, 128, 80, 1})
    ->Args({64, 128, 160, 1})
    ->Args({128, 128, 40, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Forward only (inference), same shapes.
static void BM_Conv3x3Forward(benchmark::State& state) {
  const int64_t cin = state.range(0), cout = state.range(1), hw = state.range(2), stride = state.range(3);
  Rng rng(1);
  Var<float> x(Tensor<float>::normal({1, cin, hw, hw}, rng));
  Var<float> w(Tensor<float>::normal({cout, cin, 3, 3}, rng, 0.0, 0.05));
  Var<float> b(Tensor<float>::zeros({cout}));
  Conv2dOptions opt;
  opt.set_stride(stride).set_padding(1);
  const int64_t ho = (hw + 2 - 3) / stride + 1;
  for (auto _ : state) {
    Var<float> y = conv2d(x, w, b, opt);
    benchmark::DoNotOptimize(y.value().data());
  }
  const double flops = 2.0 * double(cout) * double(cin * 9) * double(ho * ho);
  state.counters["GFLOP"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Conv3x3Forward)
    ->Args({64, 128, 160, 2})
    ->Args({128, 128, 80, 1})
    ->Args({64, 128, 160, 1})
    ->Args({128, 128, 40, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
