// GEMM: our packed AVX-512 SGEMM (the default float path) against Eigen's product, on the
// shapes of the issue: 1024^3 and a convolution-sized M=128, K=1152, N=25600.
#include <benchmark/benchmark.h>

#include <Eigen/Core>

#include "autograd/autograd.h"
#include "autograd/gemm_kernel.h"

using namespace pnp;

static void run_gemm(benchmark::State& state, bool ours) {
  if (ours && !sgemm_kernel_available()) {
    state.SkipWithError("no AVX-512 on this CPU (or PNP_GEMM=eigen): our kernel is not used");
    return;
  }
  const int64_t m = state.range(0), k = state.range(1), n = state.range(2);
  Rng rng(1);
  auto a = Tensor<float>::normal({m, k}, rng), b = Tensor<float>::normal({k, n}, rng);
  auto c = Tensor<float>::zeros({m, n});
  using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::Map<const Mat> A(a.data(), m, k), B(b.data(), k, n);
  Eigen::Map<Mat> C(c.data(), m, n);
  for (auto _ : state) {
    if (ours)
      sgemm_packed(false, false, m, n, k, 1.0f, a.data(), k, b.data(), n, 0.0f, c.data(), n);
    else
      C.noalias() = A * B;
    benchmark::DoNotOptimize(c.data());
  }
  const double flops = 2.0 * double(m) * double(n) * double(k);
  state.counters["GFLOP"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

static void BM_GemmOurs(benchmark::State& state) { run_gemm(state, true); }
static void BM_GemmEigen(benchmark::State& state) { run_gemm(state, false); }
BENCHMARK(BM_GemmOurs)
    ->Args({1024, 1024, 1024})
    ->Args({128, 1152, 25600})
    ->Args({64, 576, 10200})
    ->Args({128, 1152, 6560})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_GemmEigen)->Args({1024, 1024, 1024})->Args({128, 1152, 25600})->Unit(benchmark::kMillisecond)->UseRealTime();
