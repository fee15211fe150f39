// conv2d forward + backward (dX and dW), batch 1, float: the four shapes of the issue.
// Args: Cin, Cout, H (= W), stride. GFLOP/s counts 3 GEMM-equivalents (forward, dX, dW).
#include <benchmark/benchmark.h>

#include "autograd/autograd.h"

using namespace pnp;

// One 3x3, padding-1 convolution case: Args Cin, Cout, H (= W), stride.
struct ConvCase {
  explicit ConvCase(const benchmark::State& state)
      : cin(state.range(0)), cout(state.range(1)), hw(state.range(2)), stride(state.range(3)), ho((hw + 2 - 3) / stride + 1) {
    Rng rng(1);
    x = Var<float>::parameter(Tensor<float>::normal({1, cin, hw, hw}, rng));
    w = Var<float>::parameter(Tensor<float>::normal({cout, cin, 3, 3}, rng, 0.0, 0.05));
    b = Var<float>::parameter(Tensor<float>::zeros({cout}));
    gy = Tensor<float>::normal({1, cout, ho, ho}, rng);
    opt.set_stride(stride).set_padding(1);
  }
  double forward_flops() const { return 2.0 * double(cout) * double(cin * 9) * double(ho * ho); }
  int64_t cin, cout, hw, stride, ho;
  Var<float> x, w, b;
  Tensor<float> gy;
  Conv2dOptions opt;
};

static void BM_Conv3x3ForwardBackward(benchmark::State& state) {
  ConvCase c(state);
  for (auto _ : state) {
    Var<float> y = conv2d(c.x, c.w, c.b, c.opt);
    y.backward(c.gy);
    c.x.zero_grad();
    c.w.zero_grad();
    c.b.zero_grad();
  }
  state.counters["GFLOP"] = benchmark::Counter(3.0 * c.forward_flops() * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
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
  ConvCase c(state);
  NoGradGuard no_grad;
  for (auto _ : state) {
    Var<float> y = conv2d(c.x, c.w, c.b, c.opt);
    benchmark::DoNotOptimize(y.value().data());
  }
  state.counters["GFLOP"] = benchmark::Counter(c.forward_flops() * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Conv3x3Forward)
    ->Args({64, 128, 160, 2})
    ->Args({128, 128, 80, 1})
    ->Args({64, 128, 160, 1})
    ->Args({128, 128, 40, 1})
    ->Args({64, 64, 100, 1})    // the synthetic config's 1/4 map (cross-scale t00, fpn_out, header)
    ->Args({32, 32, 200, 1})    // its stem2
    ->Args({128, 128, 160, 1})  // the nuScenes config's 1/4 map
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
