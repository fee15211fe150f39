// The caching allocator's effect: a 4 MiB tensor allocated, written once and freed per
// iteration, with caching on (blocks reused, pages already touched) and off (fresh pages from
// the kernel every time, ~10 us each). glibc's mmap threshold is raised by runtime_init, so
// "off" goes through aligned_alloc/free of large blocks, which still returns them to the kernel
// once they exceed the mmap threshold of the process default; we force that with malloc_trim.
#include <benchmark/benchmark.h>
#include <malloc.h>

#include "autograd/autograd.h"

using namespace pnp;

static void BM_TensorAllocTouch(benchmark::State& state) {
  const bool caching = state.range(0) != 0;
  const int64_t floats = state.range(1);
  auto& alloc = CachingAllocator::instance();
  alloc.set_caching(caching);
  for (auto _ : state) {
    Tensor<float> t = Tensor<float>::empty({floats});
    for (int64_t i = 0; i < floats; i += 1024) t[i] = 1.0f;  // touch every page
    benchmark::DoNotOptimize(t.data());
    if (!caching) {
      t = Tensor<float>();
      malloc_trim(0);  // what glibc does by default for large frees: hand pages back
    }
  }
  alloc.set_caching(true);
  state.SetBytesProcessed(int64_t(state.iterations()) * floats * 4);
  state.SetLabel(caching ? "caching" : "no caching (fresh pages)");
}
BENCHMARK(BM_TensorAllocTouch)->Args({1, 1 << 20})->Args({0, 1 << 20})->Args({1, 1 << 16})->Args({0, 1 << 16});
