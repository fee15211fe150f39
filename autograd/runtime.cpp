// Runtime set-up; see runtime.h and Note [Threading].
#include "autograd/runtime.h"

#include <malloc.h>
#include <omp.h>

#include <mutex>
#if defined(__SSE__)
#include <xmmintrin.h>
#endif

namespace pnp {

void set_flush_denormals() {
#if defined(__SSE__)
  _mm_setcsr(_mm_getcsr() | 0x8040);  // FTZ (bit 15) | DAZ (bit 6)
#endif
}

static void init_pool_threads() {
#pragma omp parallel
  set_flush_denormals();
}

void runtime_init() {
  static std::once_flag once;
  std::call_once(once, [] {
    mallopt(M_MMAP_THRESHOLD, 1 << 30);  // keep large blocks in the heap, not in fresh mmaps
    mallopt(M_TRIM_THRESHOLD, 1 << 30);  // and do not hand freed heap top back to the kernel
    set_flush_denormals();
    init_pool_threads();
  });
}

int num_threads() { return omp_get_max_threads(); }

void set_num_threads(int threads) {
  omp_set_num_threads(threads);
  init_pool_threads();
}

}  // namespace pnp
