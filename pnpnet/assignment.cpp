// The Hungarian method with lexicographic (forbidden, cost) pairs; see assignment.h.
#include "pnpnet/assignment.h"

#include <cmath>
#include <limits>

#include "autograd/error.h"

namespace pnp {

namespace {

// A cost as (forbidden entries used, sum of the allowed costs), ordered lexicographically.
struct Lex {
  int64_t forbidden = 0;
  double value = 0;
  Lex operator+(const Lex& o) const { return {forbidden + o.forbidden, value + o.value}; }
  Lex operator-(const Lex& o) const { return {forbidden - o.forbidden, value - o.value}; }
  Lex& operator+=(const Lex& o) { return *this = *this + o; }
  Lex& operator-=(const Lex& o) { return *this = *this - o; }
  bool operator<(const Lex& o) const { return forbidden != o.forbidden ? forbidden < o.forbidden : value < o.value; }
};

const Lex kInfinity{std::numeric_limits<int64_t>::max() / 4, 0};

// Minimum-cost assignment of every row of an n x m matrix (n <= m), 0-based: the column of each row.
std::vector<int64_t> hungarian(const std::vector<Lex>& a, int64_t n, int64_t m) {
  // 1-based with a virtual column 0 (the e-maxx formulation): p[j] = the row on column j (0 = none).
  std::vector<Lex> u(size_t(n + 1)), v(size_t(m + 1)), minv(size_t(m + 1));
  std::vector<int64_t> p(size_t(m + 1), 0), way(size_t(m + 1), 0);
  std::vector<uint8_t> used(size_t(m + 1));
  for (int64_t i = 1; i <= n; ++i) {
    p[0] = i;
    int64_t j0 = 0;
    std::fill(minv.begin(), minv.end(), kInfinity);
    std::fill(used.begin(), used.end(), 0);
    do {  // Dijkstra over the columns, from row i, on reduced costs a - u - v >= 0
      used[size_t(j0)] = 1;
      const int64_t i0 = p[size_t(j0)];
      Lex delta = kInfinity;
      int64_t j1 = 0;
      for (int64_t j = 1; j <= m; ++j) {
        if (used[size_t(j)]) continue;
        const Lex reduced = a[size_t((i0 - 1) * m + (j - 1))] - u[size_t(i0)] - v[size_t(j)];
        if (reduced < minv[size_t(j)]) minv[size_t(j)] = reduced, way[size_t(j)] = j0;
        if (minv[size_t(j)] < delta) delta = minv[size_t(j)], j1 = j;  // strict: the lowest column wins ties
      }
      for (int64_t j = 0; j <= m; ++j) {
        if (used[size_t(j)]) {
          u[size_t(p[size_t(j)])] += delta;
          v[size_t(j)] -= delta;
        } else {
          minv[size_t(j)] -= delta;
        }
      }
      j0 = j1;
    } while (p[size_t(j0)] != 0);
    do {  // flip the augmenting path
      const int64_t j1 = way[size_t(j0)];
      p[size_t(j0)] = p[size_t(j1)];
      j0 = j1;
    } while (j0 != 0);
  }
  std::vector<int64_t> column_of(size_t(n), -1);
  for (int64_t j = 1; j <= m; ++j)
    if (p[size_t(j)] != 0) column_of[size_t(p[size_t(j)] - 1)] = j - 1;
  return column_of;
}

}  // namespace

Assignment solve_assignment(const AssignmentProblem& problem) {
  const int64_t R = problem.rows, C = problem.cols;
  PNP_CHECK(R >= 0 && C >= 0 && int64_t(problem.cost.size()) == R * C, "solve_assignment: cost has ", problem.cost.size(),
            " entries for a ", R, " x ", C, " problem");
  PNP_CHECK(problem.allowed.empty() || int64_t(problem.allowed.size()) == R * C, "solve_assignment: allowed has ", problem.allowed.size(),
            " entries for a ", R, " x ", C, " problem");
  Assignment out;
  out.row_to_col.assign(size_t(R), -1);
  out.col_to_row.assign(size_t(C), -1);
  if (R == 0 || C == 0) return out;
  const bool transpose = R > C;  // the method assigns every row: it needs rows <= columns
  const int64_t n = transpose ? C : R, m = transpose ? R : C;
  const double sign = problem.objective == Objective::Maximize ? -1.0 : 1.0;
  auto allowed = [&](int64_t r, int64_t c) {
    const size_t k = size_t(r * C + c);
    return (problem.allowed.empty() || problem.allowed[k] != 0) && std::isfinite(problem.cost[k]);
  };
  std::vector<Lex> a(size_t(n * m));  // [n, m]
  for (int64_t r = 0; r < R; ++r)
    for (int64_t c = 0; c < C; ++c) {
      const Lex entry = allowed(r, c) ? Lex{0, sign * problem.cost[size_t(r * C + c)]} : Lex{1, 0};
      a[size_t(transpose ? c * m + r : r * m + c)] = entry;
    }
  const std::vector<int64_t> column_of = hungarian(a, n, m);
  for (int64_t i = 0; i < n; ++i) {
    const int64_t r = transpose ? column_of[size_t(i)] : i, c = transpose ? i : column_of[size_t(i)];
    if (r < 0 || c < 0 || !allowed(r, c)) continue;  // a forbidden pair fills a row the allowed graph cannot
    out.row_to_col[size_t(r)] = c;
    out.col_to_row[size_t(c)] = r;
    ++out.pairs;
    out.total += problem.cost[size_t(r * C + c)];
  }
  return out;
}

}  // namespace pnp
