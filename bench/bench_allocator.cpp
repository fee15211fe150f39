// The caching allocator's effect on the trap it exists for: a 4 MiB (or 256 KiB) buffer taken,
// written once a page and given back per iteration.
//   caching:     a Tensor from our caching allocator (a free-list hit; its pages are resident)
//   fresh pages: mmap + munmap per iteration, which is what glibc's default malloc does for
//                blocks above its mmap threshold (128 KiB by default), so every page is touched
//                fresh (~10 us each on these machines). Our runtime_init raises that threshold,
//                so this case calls mmap directly rather than through malloc.
#include <benchmark/benchmark.h>
#include <sys/mman.h>

#include "autograd/autograd.h"

using namespace pnp;

static void touch_pages(float* p, int64_t floats) {
  for (int64_t i = 0; i < floats; i += 1024) p[i] = 1.0f;
  benchmark::DoNotOptimize(p);
}

static void BM_AllocTouchCaching(benchmark::State& state) {
  const int64_t floats = state.range(0);
  for (auto _ : state) {
    Tensor<float> t = Tensor<float>::empty({floats});
    touch_pages(t.data(), floats);
  }
  state.SetBytesProcessed(int64_t(state.iterations()) * floats * 4);
}

static void BM_AllocTouchFreshPages(benchmark::State& state) {
  const int64_t floats = state.range(0);
  const size_t bytes = size_t(floats) * sizeof(float);
  for (auto _ : state) {
    void* p = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) {
      state.SkipWithError("mmap failed");
      return;
    }
    touch_pages(static_cast<float*>(p), floats);
    munmap(p, bytes);
  }
  state.SetBytesProcessed(int64_t(state.iterations()) * floats * 4);
}
BENCHMARK(BM_AllocTouchCaching)->Arg(1 << 20)->Arg(1 << 16);
BENCHMARK(BM_AllocTouchFreshPages)->Arg(1 << 20)->Arg(1 << 16);
