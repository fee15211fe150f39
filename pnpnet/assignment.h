// Exact rectangular linear assignment: rows to columns, each used at most once, minimising (or
// maximising) the total cost, with forbidden entries.
//
// Semantics (those of scipy.optimize.linear_sum_assignment on a feasible problem, and of
// py-motmetrics' linear_sum_assignment with its "expensive edges" for forbidden ones):
//   1. as many pairs as the allowed entries permit (a maximum matching of the allowed graph);
//   2. among those, the least (most) total cost.
// Forbidden entries are the ones `allowed` marks 0, and every non-finite cost.
//
// Algorithm: the shortest-augmenting-path form of the Hungarian method (Kuhn 1955; Jonker and
// Volgenant 1987), one Dijkstra search over the columns per row with dual potentials, O(R^2 C)
// for R <= C (a problem with more rows than columns is solved transposed). Costs are compared as
// (forbidden entries used, cost) pairs, lexicographically, so step 1 is exact: there is no
// "large constant" to choose and no rounding of big numbers against small ones.
// Ties: the search takes the lowest column index among equal distances, so the same problem gives
// the same assignment every time.
#pragma once

#include <cstdint>
#include <vector>

namespace pnp {

enum class Objective { Minimize, Maximize };

struct AssignmentProblem {
  int64_t rows = 0, cols = 0;
  std::vector<double> cost;      // [rows, cols] row-major
  std::vector<uint8_t> allowed;  // [rows, cols] row-major; empty = every finite entry is allowed
  Objective objective = Objective::Minimize;
};

struct Assignment {
  std::vector<int64_t> row_to_col;  // [rows], -1 = unassigned
  std::vector<int64_t> col_to_row;  // [cols], -1 = unassigned
  int64_t pairs = 0;                // assigned pairs
  double total = 0;                 // sum of their costs
};

// Throws when the sizes of cost / allowed do not match rows x cols.
Assignment solve_assignment(const AssignmentProblem& problem);

}  // namespace pnp
