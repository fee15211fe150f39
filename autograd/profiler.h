// The op profiler behind `pnp_train --profile` and `pnp_eval --profile`: time by op kind, forward
// and backward, with call counts and GFLOP/s, printed as a table after the run (as PyTorch's
// profiler prints its key averages). See Note [Profiler].
//
// Note [Profiler]
//   Every op opens a ProfileScope (PNP_PROFILE_OP) as its first statement, so its forward is
//   timed from entry to the return of record_op; Tape::run_backward times each node's closure
//   under the op's name. Scopes nest on a per-thread stack: a scope's self time is its time minus
//   its children's, so an op built from other ops, or a named region of the trainer
//   (ProfilePhase::kRegion: the loader wait, the optimizer step), never counts twice. An op that
//   knows its arithmetic (conv2d, linear, matmul, the LSTM) reports it with profile_add_flops to
//   the innermost open scope; GFLOP/s is that over the self time. Off (the default), a scope costs
//   one relaxed atomic load; on, two clock reads, a string and one locked map update. Counts and
//   times are of the thread that ran the op (OpenMP work inside an op belongs to it; FLOPs a GEMM
//   reports from a worker thread, which has no open scope, are not counted).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace pnp {

enum class ProfilePhase { kForward, kBackward, kRegion };

struct ProfileRow {
  std::string name;
  ProfilePhase phase = ProfilePhase::kForward;
  int64_t calls = 0;
  double self_s = 0, total_s = 0;  // total includes nested scopes
  double flops = 0;                // reported by the op (0: not counted)
};

class Profiler {
 public:
  // On: clears what was recorded and starts the wall clock the table's percentages refer to.
  static void set_enabled(bool enabled);
  static bool enabled();
  // Every row recorded since set_enabled(true), largest self time first.
  static std::vector<ProfileRow> rows();
  // Seconds since set_enabled(true).
  static double wall_seconds();
  // The table: one line per (name, phase), at most max_rows lines, then the totals.
  static std::string table(int max_rows = 40);
};

// RAII: times the enclosing block under `name` (a string literal or a string that outlives the
// scope) when the profiler is on.
class ProfileScope {
 public:
  ProfileScope(const char* name, ProfilePhase phase);
  ~ProfileScope();
  ProfileScope(const ProfileScope&) = delete;
  ProfileScope& operator=(const ProfileScope&) = delete;

 private:
  bool active_;
};

// Adds floating-point operations to the innermost open scope of this thread (nothing when off).
void profile_add_flops(double flops);

}  // namespace pnp

#define PNP_PROFILE_OP(name) const ::pnp::ProfileScope pnp_profile_scope_(name, ::pnp::ProfilePhase::kForward)
#define PNP_PROFILE_REGION(name) const ::pnp::ProfileScope pnp_profile_region_(name, ::pnp::ProfilePhase::kRegion)
