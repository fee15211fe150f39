// The op profiler; see profiler.h and Note [Profiler].
#include "autograd/profiler.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <map>
#include <mutex>
#include <utility>

namespace pnp {

namespace {

using Clock = std::chrono::steady_clock;

struct OpenScope {
  const char* name;
  ProfilePhase phase;
  Clock::time_point start;
  double child_s = 0;  // time of the scopes nested in this one
  double flops = 0;
};

std::atomic<bool> profiling{false};
std::mutex table_mutex;
std::map<std::pair<std::string, ProfilePhase>, ProfileRow> table_rows;  // guarded by table_mutex
Clock::time_point started;                                              // guarded by table_mutex
thread_local std::vector<OpenScope> open_scopes;

const char* phase_name(ProfilePhase phase) {
  switch (phase) {
    case ProfilePhase::kForward:
      return "forward";
    case ProfilePhase::kBackward:
      return "backward";
    case ProfilePhase::kRegion:
      return "region";
  }
  return "?";
}

// "12.345 s", "81.2 ms", "950 us"
std::string format_seconds(double s) {
  char buffer[32];
  if (s >= 1)
    std::snprintf(buffer, sizeof buffer, "%.3f s", s);
  else if (s >= 1e-3)
    std::snprintf(buffer, sizeof buffer, "%.1f ms", s * 1e3);
  else
    std::snprintf(buffer, sizeof buffer, "%.0f us", s * 1e6);
  return buffer;
}

}  // namespace

void Profiler::set_enabled(bool enabled) {
  if (enabled) {
    std::lock_guard<std::mutex> lock(table_mutex);
    table_rows.clear();
    started = Clock::now();
  }
  profiling.store(enabled, std::memory_order_relaxed);
}

bool Profiler::enabled() { return profiling.load(std::memory_order_relaxed); }

double Profiler::wall_seconds() {
  std::lock_guard<std::mutex> lock(table_mutex);
  return std::chrono::duration<double>(Clock::now() - started).count();
}

std::vector<ProfileRow> Profiler::rows() {
  std::vector<ProfileRow> out;
  {
    std::lock_guard<std::mutex> lock(table_mutex);
    for (const auto& entry : table_rows) out.push_back(entry.second);
  }
  std::stable_sort(out.begin(), out.end(), [](const ProfileRow& a, const ProfileRow& b) { return a.self_s > b.self_s; });
  return out;
}

std::string Profiler::table(int max_rows) {
  const std::vector<ProfileRow> all = rows();
  const double wall = wall_seconds();
  double self_total = 0, op_total = 0;
  for (const ProfileRow& r : all) {
    self_total += r.self_s;
    if (r.phase != ProfilePhase::kRegion) op_total += r.self_s;
  }
  std::string out;
  char line[256];
  const char* rule = "------------------------------  --------  ------------  -------  ------------  ----------  --------\n";
  out += rule;
  std::snprintf(line, sizeof line, "%-30s  %-8s  %12s  %7s  %12s  %10s  %8s\n", "Name", "Phase", "Self CPU", "Self %", "CPU total", "Calls",
                "GFLOP/s");
  out += line;
  out += rule;
  int shown = 0;
  for (const ProfileRow& r : all) {
    if (shown++ == max_rows) break;
    char gflops[32] = "";
    if (r.flops > 0 && r.self_s > 0) std::snprintf(gflops, sizeof gflops, "%.1f", r.flops / r.self_s * 1e-9);
    std::snprintf(line, sizeof line, "%-30.30s  %-8s  %12s  %6.1f%%  %12s  %10lld  %8s\n", r.name.c_str(), phase_name(r.phase),
                  format_seconds(r.self_s).c_str(), wall > 0 ? 100.0 * r.self_s / wall : 0.0, format_seconds(r.total_s).c_str(),
                  static_cast<long long>(r.calls), gflops);
    out += line;
  }
  out += rule;
  if (int(all.size()) > max_rows) {
    std::snprintf(line, sizeof line, "(%d more rows not shown)\n", int(all.size()) - max_rows);
    out += line;
  }
  std::snprintf(line, sizeof line, "Ops: %s of %s wall (%.1f%%); named regions: %s; the rest (outside any scope): %s\n",
                format_seconds(op_total).c_str(), format_seconds(wall).c_str(), wall > 0 ? 100.0 * op_total / wall : 0.0,
                format_seconds(self_total - op_total).c_str(), format_seconds(std::max(0.0, wall - self_total)).c_str());
  out += line;
  return out;
}

ProfileScope::ProfileScope(const char* name, ProfilePhase phase) : active_(Profiler::enabled()) {
  if (active_) open_scopes.push_back(OpenScope{name, phase, Clock::now()});
}

ProfileScope::~ProfileScope() {
  if (!active_ || open_scopes.empty()) return;
  const OpenScope scope = open_scopes.back();
  open_scopes.pop_back();
  const double total = std::chrono::duration<double>(Clock::now() - scope.start).count();
  if (!open_scopes.empty()) open_scopes.back().child_s += total;
  std::lock_guard<std::mutex> lock(table_mutex);
  ProfileRow& row = table_rows[{std::string(scope.name), scope.phase}];
  if (row.calls == 0) row.name = scope.name, row.phase = scope.phase;
  row.calls += 1;
  row.self_s += total - scope.child_s;
  row.total_s += total;
  row.flops += scope.flops;
}

void profile_add_flops(double flops) {
  if (Profiler::enabled() && !open_scopes.empty()) open_scopes.back().flops += flops;
}

}  // namespace pnp
