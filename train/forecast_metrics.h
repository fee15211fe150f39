// The paper's system metrics on boxes that carry forecasts (Table 3 and Appendix C), on every
// 10 Hz frame and all objects, occluded ones included:
//   * AP and maximum recall at BEV IoU 0.1 and 0.5 (detection_metrics.h's greedy matching);
//   * ADE (the mean of the displacement errors at 1, 2 and 3 s) and FDE (at 3 s) of the forecasts
//     of the true positives at IoU 0.5, at the operating points where the recall at IoU 0.1
//     reaches 60% and 90%. Decision: the operating point is read at IoU 0.1 (the paper's w/o-track
//     row reaches only 84.6% recall at IoU 0.5 yet reports "90% TP"); null where never reached.
//     A true positive counts where its object's future is annotated at all three horizons.
//   * the FDE at 1, 2 and 3 s against recall at IoU 0.1 (Appendix C's curves).
#pragma once

#include <array>
#include <nlohmann/json.hpp>
#include <vector>

#include "data/frames.h"
#include "train/detection_metrics.h"
#include "train/nusc_eval.h"

namespace pnp {

struct ForecastBox {  // a prediction: the box of its frame and its future centres, in that frame's coordinates
  ScoredBox box;
  std::vector<std::array<double, 2>> future;  // [waypoints] at +step, +2 step, ...
};

struct FutureTruth {  // a ground-truth object and its annotated future (BoxLabel::future)
  ScoredBox box;
  std::vector<std::array<double, 2>> future;
  std::vector<uint8_t> valid;
};

struct ForecastMetricsConfig {
  std::vector<double> iou_thresholds = {0.1, 0.5};
  double tp_iou = 0.5, recall_iou = 0.1;
  std::vector<double> recall_levels = {0.6, 0.9};
  double step_s = 0.5;                         // the waypoints' spacing
  std::vector<double> horizons_s = {1, 2, 3};  // ADE averages these; FDE is the last
};

// {"AP@IoU0.1", "AP@IoU0.5", "max_recall@IoU0.1", "max_recall@IoU0.5", "ADE@recall0.6",
//  "FDE@recall0.6", "ADE@recall0.9", "FDE@recall0.9"} (metres; null where not reached).
nlohmann::ordered_json forecast_system_metrics(const std::vector<ForecastBox>& predictions, const std::vector<FutureTruth>& truth,
                                               const ForecastMetricsConfig& config = {});

struct FdeCurve {
  std::vector<double> recall;            // at IoU 0.1, 0.05 apart up to the highest reached
  std::vector<std::vector<double>> fde;  // [horizon][recall point] metres (NaN: no true positive)
};
FdeCurve fde_against_recall(const std::vector<ForecastBox>& predictions, const std::vector<FutureTruth>& truth,
                            const ForecastMetricsConfig& config = {});

}  // namespace pnp
