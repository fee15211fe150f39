// HOTA per sequence and combined; see hota.h (Note [HOTA on nuScenes frames]).
#include "train/hota.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>

#include "pnpnet/assignment.h"

namespace pnp {

namespace {

const double kEps = std::numeric_limits<double>::epsilon();

// Sequence-local ids 0..n-1 in order of first appearance.
struct IdMap {
  std::unordered_map<int64_t, int64_t> index;
  int64_t of(int64_t id) { return index.try_emplace(id, int64_t(index.size())).first->second; }
};

// [G, P] row-major similarity of a frame.
std::vector<double> similarities(const HotaFrame& f, double zero_distance_m) {
  std::vector<double> s;
  s.reserve(f.gt.size() * f.pred.size());
  for (const HotaBox& g : f.gt)
    for (const HotaBox& p : f.pred) s.push_back(std::max(0.0, 1.0 - std::hypot(g.x - p.x, g.y - p.y) / zero_distance_m));
  return s;
}

// TrackEval's _compute_final_fields for one alpha.
void finish(HotaMetrics& m, double tp, double fn, double fp, double ass_a, double ass_re, double ass_pr, double loc_a, int k) {
  const double det_re = tp / std::max(1.0, tp + fn), det_pr = tp / std::max(1.0, tp + fp), det_a = tp / std::max(1.0, tp + fn + fp);
  const double hota = std::sqrt(det_a * ass_a);
  m.curve[size_t(k)] = hota;
  m.hota += hota, m.det_a += det_a, m.ass_a += ass_a, m.loc_a += loc_a;  // sums here, means in hota_combine
  m.det_re += det_re, m.det_pr += det_pr, m.ass_re += ass_re, m.ass_pr += ass_pr;
  if (k == 0) m.hota0 = hota, m.loc_a0 = loc_a;
  if (k == 9) m.tp = int64_t(tp), m.fn = int64_t(fn), m.fp = int64_t(fp);
}

}  // namespace

double hota_alpha(int k) { return 0.05 + 0.05 * double(k); }

HotaCounts hota_sequence(const HotaSequence& sequence, double zero_distance_m) {
  HotaCounts c;
  IdMap gt_ids, pred_ids;
  int64_t gt_boxes = 0, pred_boxes = 0;
  for (const HotaFrame& f : sequence) {
    for (const HotaBox& b : f.gt) gt_ids.of(b.id);
    for (const HotaBox& b : f.pred) pred_ids.of(b.id);
    gt_boxes += int64_t(f.gt.size()), pred_boxes += int64_t(f.pred.size());
  }
  if (pred_boxes == 0 || gt_boxes == 0) {  // TrackEval's quick returns
    for (int k = 0; k < kHotaAlphas; ++k) c.fn[size_t(k)] = double(pred_boxes == 0 ? gt_boxes : 0), c.loc_a[size_t(k)] = 1.0;
    if (pred_boxes != 0)
      for (int k = 0; k < kHotaAlphas; ++k) c.fp[size_t(k)] = double(pred_boxes);
    return c;
  }
  const int64_t G = int64_t(gt_ids.index.size()), P = int64_t(pred_ids.index.size());
  // First pass: the potential matches between ids, each frame's similarity normalised Jaccard-wise.
  std::vector<double> potential(size_t(G * P), 0.0), gt_count(size_t(G), 0.0), pred_count(size_t(P), 0.0);
  for (const HotaFrame& f : sequence) {
    const size_t n = f.gt.size(), m = f.pred.size();
    const std::vector<double> s = similarities(f, zero_distance_m);
    std::vector<double> row_sum(n, 0.0), col_sum(m, 0.0);
    for (size_t i = 0; i < n; ++i)
      for (size_t j = 0; j < m; ++j) row_sum[i] += s[i * m + j], col_sum[j] += s[i * m + j];
    for (size_t i = 0; i < n; ++i)
      for (size_t j = 0; j < m; ++j) {
        const double denominator = row_sum[i] + col_sum[j] - s[i * m + j];
        if (denominator > kEps) potential[size_t(gt_ids.of(f.gt[i].id) * P + pred_ids.of(f.pred[j].id))] += s[i * m + j] / denominator;
      }
    for (const HotaBox& b : f.gt) gt_count[size_t(gt_ids.of(b.id))] += 1;
    for (const HotaBox& b : f.pred) pred_count[size_t(pred_ids.of(b.id))] += 1;
  }
  std::vector<double> alignment(size_t(G * P));
  for (int64_t g = 0; g < G; ++g)
    for (int64_t p = 0; p < P; ++p) {
      const double pm = potential[size_t(g * P + p)];
      alignment[size_t(g * P + p)] = pm / (gt_count[size_t(g)] + pred_count[size_t(p)] - pm);
    }
  // Second pass: per frame the matching that maximises alignment x similarity, TPs per alpha.
  std::vector<std::vector<double>> matches(kHotaAlphas, std::vector<double>(size_t(G * P), 0.0));
  for (const HotaFrame& f : sequence) {
    const size_t n = f.gt.size(), m = f.pred.size();
    if (n == 0 || m == 0) {
      for (int k = 0; k < kHotaAlphas; ++k) c.fp[size_t(k)] += double(m), c.fn[size_t(k)] += double(n);
      continue;
    }
    const std::vector<double> s = similarities(f, zero_distance_m);
    AssignmentProblem problem;
    problem.rows = int64_t(n), problem.cols = int64_t(m), problem.objective = Objective::Maximize;
    for (size_t i = 0; i < n; ++i)
      for (size_t j = 0; j < m; ++j)
        problem.cost.push_back(alignment[size_t(gt_ids.of(f.gt[i].id) * P + pred_ids.of(f.pred[j].id))] * s[i * m + j]);
    const Assignment a = solve_assignment(problem);
    for (int k = 0; k < kHotaAlphas; ++k) {
      double tp = 0;
      for (size_t i = 0; i < n; ++i) {
        const int64_t j = a.row_to_col[i];
        if (j < 0 || s[i * m + size_t(j)] < hota_alpha(k) - kEps) continue;
        tp += 1;
        c.loc_a[size_t(k)] += s[i * m + size_t(j)];
        matches[size_t(k)][size_t(gt_ids.of(f.gt[i].id) * P + pred_ids.of(f.pred[size_t(j)].id))] += 1;
      }
      c.tp[size_t(k)] += tp, c.fn[size_t(k)] += double(n) - tp, c.fp[size_t(k)] += double(m) - tp;
    }
  }
  for (int k = 0; k < kHotaAlphas; ++k) {
    double ass_a = 0, ass_re = 0, ass_pr = 0;
    for (int64_t g = 0; g < G; ++g)
      for (int64_t p = 0; p < P; ++p) {
        const double mc = matches[size_t(k)][size_t(g * P + p)];
        if (mc == 0) continue;
        ass_a += mc * mc / std::max(1.0, gt_count[size_t(g)] + pred_count[size_t(p)] - mc);
        ass_re += mc * mc / std::max(1.0, gt_count[size_t(g)]);
        ass_pr += mc * mc / std::max(1.0, pred_count[size_t(p)]);
      }
    const double tp = std::max(1.0, c.tp[size_t(k)]);
    c.ass_a[size_t(k)] = ass_a / tp, c.ass_re[size_t(k)] = ass_re / tp, c.ass_pr[size_t(k)] = ass_pr / tp;
    c.loc_a[size_t(k)] = std::max(1e-10, c.loc_a[size_t(k)]) / std::max(1e-10, c.tp[size_t(k)]);
  }
  return c;
}

HotaMetrics hota_combine(const std::vector<HotaCounts>& sequences) {
  HotaMetrics m;
  for (int k = 0; k < kHotaAlphas; ++k) {
    const size_t a = size_t(k);
    double tp = 0, fn = 0, fp = 0, ass_a = 0, ass_re = 0, ass_pr = 0, loc = 0;
    for (const HotaCounts& s : sequences) {
      tp += s.tp[a], fn += s.fn[a], fp += s.fp[a];
      ass_a += s.ass_a[a] * s.tp[a], ass_re += s.ass_re[a] * s.tp[a], ass_pr += s.ass_pr[a] * s.tp[a], loc += s.loc_a[a] * s.tp[a];
    }
    const double w = std::max(1.0, tp);
    finish(m, tp, fn, fp, ass_a / w, ass_re / w, ass_pr / w, std::max(1e-10, loc) / std::max(1e-10, tp), k);
  }
  for (double* v : {&m.hota, &m.det_a, &m.ass_a, &m.loc_a, &m.det_re, &m.det_pr, &m.ass_re, &m.ass_pr}) *v /= kHotaAlphas;
  return m;
}

}  // namespace pnp
