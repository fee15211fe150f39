// System metrics with forecasts; see forecast_metrics.h.
#include "train/forecast_metrics.h"

#include <cmath>
#include <cstdio>
#include <limits>

#include "autograd/error.h"
#include "train/nusc_eval.h"

namespace pnp {

namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Matchings {
  IouMatching recall, tp;            // at recall_iou and at tp_iou, the same order
  std::vector<double> recall_after;  // [k] recall at recall_iou after the first k + 1 predictions
};

Matchings match(const std::vector<ForecastBox>& predictions, const std::vector<FutureTruth>& truth, const ForecastMetricsConfig& c) {
  std::vector<ScoredBox> p, g;
  for (const ForecastBox& b : predictions) p.push_back(b.box);
  for (const FutureTruth& t : truth) g.push_back(t.box);
  Matchings m{iou_matching(p, g, c.recall_iou), iou_matching(p, g, c.tp_iou), {}};
  int64_t tp = 0;
  for (int64_t i : m.recall.order) {
    tp += m.recall.match[size_t(i)] >= 0;
    m.recall_after.push_back(g.empty() ? 0.0 : double(tp) / double(g.size()));
  }
  return m;
}

// The waypoint index of a horizon (1 s at 0.5 s steps: index 1).
size_t waypoint(double horizon_s, double step_s) { return size_t(std::lround(horizon_s / step_s)) - 1; }

// Mean displacement at each horizon over the true positives (at tp_iou) among the first `count`
// predictions of the order; `all_horizons`: only those valid at every horizon (ADE / FDE).
std::vector<double> displacements(const std::vector<ForecastBox>& predictions, const std::vector<FutureTruth>& truth, const Matchings& m,
                                  size_t count, const ForecastMetricsConfig& c, bool all_horizons) {
  std::vector<double> sum(c.horizons_s.size(), 0.0);
  std::vector<int64_t> n(c.horizons_s.size(), 0);
  for (size_t k = 0; k < count; ++k) {
    const int64_t i = m.tp.order[k], g = m.tp.match[size_t(i)];
    if (g < 0) continue;
    const FutureTruth& t = truth[size_t(g)];
    const ForecastBox& p = predictions[size_t(i)];
    bool every = true;
    for (double h : c.horizons_s) {
      const size_t w = waypoint(h, c.step_s);
      every &= w < t.valid.size() && t.valid[w] && w < p.future.size();
    }
    for (size_t h = 0; h < c.horizons_s.size(); ++h) {
      const size_t w = waypoint(c.horizons_s[h], c.step_s);
      if (all_horizons ? !every : !(w < t.valid.size() && t.valid[w] && w < p.future.size())) continue;
      sum[h] += std::hypot(p.future[w][0] - t.future[w][0], p.future[w][1] - t.future[w][1]);
      ++n[h];
    }
  }
  std::vector<double> out(sum.size());
  for (size_t h = 0; h < sum.size(); ++h) out[h] = n[h] ? sum[h] / double(n[h]) : kNaN;
  return out;
}

// How many predictions of the order it takes to reach `recall`, 0 when it is never reached.
size_t predictions_for_recall(const Matchings& m, double recall) {
  for (size_t k = 0; k < m.recall_after.size(); ++k)
    if (m.recall_after[k] >= recall - 1e-12) return k + 1;
  return 0;
}

}  // namespace

nlohmann::ordered_json forecast_system_metrics(const std::vector<ForecastBox>& predictions, const std::vector<FutureTruth>& truth,
                                               const ForecastMetricsConfig& c) {
  std::vector<ScoredBox> p, g;
  for (const ForecastBox& b : predictions) p.push_back(b.box);
  for (const FutureTruth& t : truth) g.push_back(t.box);
  nlohmann::ordered_json out = system_metrics(p, g, c.iou_thresholds);
  const Matchings m = match(predictions, truth, c);
  for (double level : c.recall_levels) {
    char ade_key[32], fde_key[32];
    std::snprintf(ade_key, sizeof ade_key, "ADE@recall%.1f", level);
    std::snprintf(fde_key, sizeof fde_key, "FDE@recall%.1f", level);
    const size_t count = predictions_for_recall(m, level);
    const std::vector<double> d =
        count ? displacements(predictions, truth, m, count, c, true) : std::vector<double>(c.horizons_s.size(), kNaN);
    double ade = 0;
    for (double x : d) ade += x;
    ade /= double(d.size());
    out[ade_key] = std::isnan(ade) ? nlohmann::ordered_json(nullptr) : nlohmann::ordered_json(ade);
    out[fde_key] = std::isnan(d.back()) ? nlohmann::ordered_json(nullptr) : nlohmann::ordered_json(d.back());
  }
  return out;
}

FdeCurve fde_against_recall(const std::vector<ForecastBox>& predictions, const std::vector<FutureTruth>& truth,
                            const ForecastMetricsConfig& c) {
  FdeCurve out;
  out.fde.assign(c.horizons_s.size(), {});
  const Matchings m = match(predictions, truth, c);
  const double top = m.recall_after.empty() ? 0 : m.recall_after.back();
  for (int k = 1; k <= 20 && 0.05 * k <= top + 1e-12; ++k) {
    const double r = 0.05 * k;
    const std::vector<double> d = displacements(predictions, truth, m, predictions_for_recall(m, r), c, false);
    out.recall.push_back(r);
    for (size_t h = 0; h < d.size(); ++h) out.fde[h].push_back(d[h]);
  }
  return out;
}

}  // namespace pnp
