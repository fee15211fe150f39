// conv2d forward + backward (dX and dW), batch 1, float: the four shapes of the issue, NCHW
// (conv2d) and channels-last (conv2d_nhwc, the backbone's layout: the *Nhwc rows).
// Args: Cin, Cout, H (= W), stride. GFLOP/s counts 3 GEMM-equivalents (forward, dX, dW) of the
// direct convolution: a direct-equivalent rate where Winograd runs (3x3 stride 1), which can
// exceed the machine's peak; PNP_CONV=direct times the direct GEMMs.
#include <benchmark/benchmark.h>

#include "autograd/autograd.h"

using namespace pnp;

// One 3x3, padding-1 convolution case: Args Cin, Cout, H (= W), stride.
struct ConvCase {
  ConvCase(const benchmark::State& state, bool channels_last)
      : cin(state.range(0)),
        cout(state.range(1)),
        hw(state.range(2)),
        stride(state.range(3)),
        ho((hw + 2 - 3) / stride + 1),
        nhwc(channels_last) {
    Rng rng(1);
    x = Var<float>::parameter(Tensor<float>::normal(nhwc ? Shape{1, hw, hw, cin} : Shape{1, cin, hw, hw}, rng));
    w = Var<float>::parameter(Tensor<float>::normal({cout, cin, 3, 3}, rng, 0.0, 0.05));
    b = Var<float>::parameter(Tensor<float>::zeros({cout}));
    gy = Tensor<float>::normal(nhwc ? Shape{1, ho, ho, cout} : Shape{1, cout, ho, ho}, rng);
    opt.set_stride(stride).set_padding(1);
  }
  Var<float> forward() const { return nhwc ? conv2d_nhwc(x, w, b, opt) : conv2d(x, w, b, opt); }
  double forward_flops() const { return 2.0 * double(cout) * double(cin * 9) * double(ho * ho); }
  int64_t cin, cout, hw, stride, ho;
  bool nhwc;
  Var<float> x, w, b;
  Tensor<float> gy;
  Conv2dOptions opt;
};

namespace {

void run_forward_backward(benchmark::State& state, bool nhwc) {
  ConvCase c(state, nhwc);
  for (auto _ : state) {
    Var<float> y = c.forward();
    y.backward(c.gy);
    c.x.zero_grad();
    c.w.zero_grad();
    c.b.zero_grad();
  }
  state.counters["GFLOP"] = benchmark::Counter(3.0 * c.forward_flops() * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

// Forward only (inference).
void run_forward(benchmark::State& state, bool nhwc) {
  ConvCase c(state, nhwc);
  NoGradGuard no_grad;
  for (auto _ : state) {
    Var<float> y = c.forward();
    benchmark::DoNotOptimize(y.value().data());
  }
  state.counters["GFLOP"] = benchmark::Counter(c.forward_flops() * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

// One gradient alone, channels-last: the forward, then dX (part 0) or dW (part 1) only.
void run_one_gradient(benchmark::State& state, int part) {
  ConvCase c(state, true);
  Var<float> x = part == 0 ? c.x : Var<float>(c.x.value()), w = part == 1 ? c.w : Var<float>(c.w.value());
  for (auto _ : state) {
    Var<float> y = conv2d_nhwc(x, w, Var<float>(), c.opt);
    y.backward(c.gy);
    x.zero_grad();
    w.zero_grad();
  }
  state.counters["GFLOP"] = benchmark::Counter(2.0 * c.forward_flops() * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

void issue_shapes(benchmark::internal::Benchmark* b) {
  b->Args({64, 128, 160, 2})->Args({128, 128, 80, 1})->Args({64, 128, 160, 1})->Args({128, 128, 40, 1});
  b->Unit(benchmark::kMillisecond)->UseRealTime();
}

void backbone_shapes(benchmark::internal::Benchmark* b) {
  issue_shapes(b);
  b->Args({64, 64, 100, 1})        // the synthetic config's 1/4 map (cross-scale t00, fpn_out, header)
      ->Args({32, 32, 200, 1})     // its stem2
      ->Args({128, 128, 160, 1});  // the nuScenes config's 1/4 map
}

}  // namespace

static void BM_Conv3x3ForwardBackward(benchmark::State& state) { run_forward_backward(state, false); }
static void BM_Conv3x3ForwardBackwardNhwc(benchmark::State& state) { run_forward_backward(state, true); }
static void BM_Conv3x3Forward(benchmark::State& state) { run_forward(state, false); }
static void BM_Conv3x3ForwardNhwc(benchmark::State& state) { run_forward(state, true); }
static void BM_Conv3x3ForwardInputGradNhwc(benchmark::State& state) { run_one_gradient(state, 0); }
static void BM_Conv3x3ForwardWeightGradNhwc(benchmark::State& state) { run_one_gradient(state, 1); }
BENCHMARK(BM_Conv3x3ForwardBackward)->Apply(issue_shapes);
BENCHMARK(BM_Conv3x3ForwardInputGradNhwc)->Apply(issue_shapes);
BENCHMARK(BM_Conv3x3ForwardWeightGradNhwc)->Apply(issue_shapes);
BENCHMARK(BM_Conv3x3ForwardBackwardNhwc)->Apply(issue_shapes);
BENCHMARK(BM_Conv3x3Forward)->Apply(backbone_shapes);
BENCHMARK(BM_Conv3x3ForwardNhwc)->Apply(backbone_shapes);
