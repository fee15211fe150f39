// The assignment solver against brute force on every shape up to 7 x 8 (random, tied, with
// forbidden entries, with all-forbidden rows; minimising and maximising), against scipy on larger
// cases (tests/data/reference_assignment.json, scripts/make_assignment_reference.py), and its
// determinism on ties.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "autograd/rng.h"
#include "common/reference.h"
#include "pnpnet/assignment.h"

using namespace pnp;

namespace {

struct Best {
  int64_t pairs = -1;
  double total = 0;
};

// Every partial assignment of the allowed entries: the most pairs, then the best total.
void brute_force(const AssignmentProblem& p, int64_t row, std::vector<uint8_t>& used, int64_t pairs, double total, Best& best) {
  if (row == p.rows) {
    const bool better_total = p.objective == Objective::Minimize ? total < best.total - 1e-12 : total > best.total + 1e-12;
    if (pairs > best.pairs || (pairs == best.pairs && better_total)) best = {pairs, total};
    return;
  }
  brute_force(p, row + 1, used, pairs, total, best);  // the row stays unassigned
  for (int64_t c = 0; c < p.cols; ++c) {
    const size_t k = size_t(row * p.cols + c);
    if (used[size_t(c)] || (!p.allowed.empty() && !p.allowed[k]) || !std::isfinite(p.cost[k])) continue;
    used[size_t(c)] = 1;
    brute_force(p, row + 1, used, pairs + 1, total + p.cost[k], best);
    used[size_t(c)] = 0;
  }
}

// The solution is a valid partial assignment of allowed entries whose count and total are those given.
void expect_valid(const AssignmentProblem& p, const Assignment& a, const std::string& what) {
  ASSERT_EQ(int64_t(a.row_to_col.size()), p.rows) << what;
  ASSERT_EQ(int64_t(a.col_to_row.size()), p.cols) << what;
  int64_t pairs = 0;
  double total = 0;
  for (int64_t r = 0; r < p.rows; ++r) {
    const int64_t c = a.row_to_col[size_t(r)];
    if (c < 0) continue;
    ASSERT_LT(c, p.cols) << what;
    ASSERT_EQ(a.col_to_row[size_t(c)], r) << what;
    const size_t k = size_t(r * p.cols + c);
    ASSERT_TRUE((p.allowed.empty() || p.allowed[k]) && std::isfinite(p.cost[k])) << what << ": a forbidden pair (" << r << ", " << c << ")";
    ++pairs, total += p.cost[k];
  }
  EXPECT_EQ(pairs, a.pairs) << what;
  EXPECT_NEAR(total, a.total, 1e-9) << what;
}

AssignmentProblem make_problem(int64_t rows, int64_t cols, int kind, Objective objective, Rng& rng) {
  AssignmentProblem p;
  p.rows = rows, p.cols = cols, p.objective = objective;
  p.cost.resize(size_t(rows * cols));
  for (double& c : p.cost) c = kind == 1 ? double(rng.randint(0, 3)) : rng.uniform(-5, 5);  // kind 1: many ties
  if (kind == 2) {  // forbidden entries, both as a mask and as infinite costs
    p.allowed.assign(p.cost.size(), 1);
    for (size_t k = 0; k < p.cost.size(); ++k) {
      const double u = rng.uniform();
      if (u < 0.25) p.allowed[k] = 0;
      if (u > 0.85) p.cost[k] = std::numeric_limits<double>::infinity();
    }
  }
  if (kind == 3) {  // one row (and one column when there are several) entirely forbidden
    p.allowed.assign(p.cost.size(), 1);
    const int64_t r = rng.randint(0, rows);
    for (int64_t c = 0; c < cols; ++c) p.allowed[size_t(r * cols + c)] = 0;
    if (cols > 1) {
      const int64_t c = rng.randint(0, cols);
      for (int64_t q = 0; q < rows; ++q) p.allowed[size_t(q * cols + c)] = 0;
    }
  }
  return p;
}

}  // namespace

TEST(Assignment, EqualsBruteForceOnEveryShapeUpTo7x8) {
  Rng rng(11);
  int64_t checked = 0;
  for (int64_t rows = 0; rows <= 7; ++rows)
    for (int64_t cols = 0; cols <= 8; ++cols)
      for (int kind = 0; kind < 4; ++kind)
        for (Objective objective : {Objective::Minimize, Objective::Maximize}) {
          if ((rows == 0 || cols == 0) && kind > 0) continue;
          const AssignmentProblem p = make_problem(rows, cols, kind, objective, rng);
          const std::string what = std::to_string(rows) + "x" + std::to_string(cols) + " kind " + std::to_string(kind) +
                                   (objective == Objective::Minimize ? " min" : " max");
          const Assignment a = solve_assignment(p);
          expect_valid(p, a, what);
          Best best;
          std::vector<uint8_t> used(size_t(cols), 0);
          brute_force(p, 0, used, 0, 0.0, best);
          ASSERT_EQ(a.pairs, best.pairs) << what;
          ASSERT_NEAR(a.total, best.total, 1e-9) << what;
          ++checked;
        }
  EXPECT_EQ(checked, 16 * 2 + 56 * 4 * 2);  // 16 shapes with an empty side (one kind), 56 others
}

TEST(Assignment, TiesGiveTheSameAssignmentEveryTime) {
  AssignmentProblem p;
  p.rows = 5, p.cols = 6;
  p.cost.assign(30, 1.0);  // every assignment is optimal
  const Assignment a = solve_assignment(p);
  EXPECT_EQ(a.pairs, 5);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(solve_assignment(p).row_to_col, a.row_to_col);
  // The lowest columns win: row r takes column r.
  for (int64_t r = 0; r < 5; ++r) EXPECT_EQ(a.row_to_col[size_t(r)], r);
}

TEST(Assignment, AForbiddenRowStaysUnassignedAndTheRestIsOptimal) {
  // Row 1 may not be assigned at all; the best cover of rows 0 and 2 is (0 -> 1) + (2 -> 0) = 3.
  AssignmentProblem p;
  p.rows = 3, p.cols = 2;
  p.cost = {5, 1, 0, 0, 2, 9};
  p.allowed = {1, 1, 0, 0, 1, 1};
  const Assignment a = solve_assignment(p);
  EXPECT_EQ(a.row_to_col, (std::vector<int64_t>{1, -1, 0}));
  EXPECT_EQ(a.total, 3);
  // More pairs beat a lower total: one pair at cost 1 loses to two pairs at 10 + 10.
  AssignmentProblem q;
  q.rows = 2, q.cols = 2;
  q.cost = {1, 10, 10, std::numeric_limits<double>::infinity()};
  const Assignment b = solve_assignment(q);
  EXPECT_EQ(b.pairs, 2);
  EXPECT_EQ(b.total, 20);
  // Sizes that do not match are refused.
  AssignmentProblem bad;
  bad.rows = 2, bad.cols = 2, bad.cost = {1, 2, 3};
  EXPECT_THROW(solve_assignment(bad), Error);
}

TEST(Assignment, EqualsScipyOnLargerCases) {
  const nlohmann::json ref = pnp::testing::load_reference("reference_assignment.json");
  int64_t cases = 0;
  for (const auto& c : ref["cases"]) {
    AssignmentProblem p;
    p.rows = c["rows"], p.cols = c["cols"];
    p.objective = c["maximize"].get<bool>() ? Objective::Maximize : Objective::Minimize;
    for (const auto& v : c["cost"]) p.cost.push_back(v.is_null() ? std::numeric_limits<double>::infinity() : v.get<double>());
    const Assignment a = solve_assignment(p);
    const std::string name = c["name"];
    expect_valid(p, a, name);
    EXPECT_EQ(a.pairs, int64_t(c["pairs"].size())) << name;
    EXPECT_NEAR(a.total, c["total"].get<double>(), 1e-9) << name;
    ++cases;
  }
  EXPECT_EQ(cases, 24);
}
