// Process-wide set-up that every computation relies on. See Note [Threading] in
// docs/architecture.md: one OpenMP pool, flush-to-zero in every thread that computes, and
// glibc told to keep freed memory (fresh pages cost ~10 us each).
#pragma once

namespace pnp {

// Idempotent; called by the allocator on first use, so user code never has to.
void runtime_init();
// Sets FTZ/DAZ (MXCSR) in the calling thread. Call it first in any thread you start.
void set_flush_denormals();
// OpenMP threads used by our kernels (default: the OpenMP default, i.e. OMP_NUM_THREADS or cores).
int num_threads();
void set_num_threads(int threads);

}  // namespace pnp
