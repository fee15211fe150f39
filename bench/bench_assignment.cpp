// The exact assignment solver (pnpnet/assignment.h) at tracking sizes:
//   50 x 100: 50 detections against 50 tracks + 50 newborn candidates (PnPNet's association, maximising)
//   200 x 200: a dense crowd, minimising
#include <benchmark/benchmark.h>

#include "autograd/rng.h"
#include "pnpnet/assignment.h"

using namespace pnp;

static void BM_Assignment(benchmark::State& state) {
  const int64_t rows = state.range(0), cols = state.range(1);
  Rng rng(5);
  AssignmentProblem p;
  p.rows = rows, p.cols = cols, p.objective = rows == 50 ? Objective::Maximize : Objective::Minimize;
  p.cost.resize(size_t(rows * cols));
  for (double& c : p.cost) c = rng.uniform(-1, 1);
  if (cols == 2 * rows) {  // the newborn columns: only C[i, M + i] is allowed in the second half
    p.allowed.assign(p.cost.size(), 1);
    for (int64_t i = 0; i < rows; ++i)
      for (int64_t j = rows; j < cols; ++j) p.allowed[size_t(i * cols + j)] = j == rows + i;
  }
  for (auto _ : state) benchmark::DoNotOptimize(solve_assignment(p).total);
}
BENCHMARK(BM_Assignment)->Args({50, 100})->Args({200, 200})->Unit(benchmark::kMicrosecond)->UseRealTime();
