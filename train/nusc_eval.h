// Evaluating nuScenes detection results files (the submission format, global coordinates) on a
// split of a nuScenes-format dataset:
//   * nusc_detection: the devkit's detection AP for a class at 0.5 / 1 / 2 / 4 m and their mean,
//     on keyframes, with the devkit's filters (boxes within the class range of the keyframe's
//     LIDAR_TOP ego pose, strictly; ground truth with num_lidar_pts + num_radar_pts == 0 dropped);
//   * system: AP and maximum recall at BEV IoU 0.1 and 0.5 on all objects (no point filter) whose
//     centre lies in the BEV range of the frame's ego coordinates; a results file holds keyframes
//     only, so here these use the keyframes (the detector's own evaluation adds every 10 Hz frame).
// The results must hold exactly the split's samples (a sample without boxes has an empty list),
// at most 500 boxes a sample, finite scores, as the devkit demands.
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "data/nuscenes.h"
#include "train/detection_metrics.h"

namespace pnp {

struct DetectionEvalConfig {
  std::string class_name = "car";
  double class_range_m = 50;                         // the devkit's class_range for car
  std::vector<double> distance_thresholds = {0.5, 1.0, 2.0, 4.0};
  std::vector<double> iou_thresholds = {0.1, 0.5};
  double bev_range_m = 50;                           // system metrics: |x|, |y| < this in the ego frame
};

struct ResultBox {
  std::array<double, 3> translation{}, size{};
  std::array<double, 4> rotation{1, 0, 0, 0};
  std::array<double, 2> velocity{};
  std::string detection_name, attribute_name;
  double detection_score = 0;
};

struct DetectionResults {
  nlohmann::ordered_json meta;
  std::vector<std::string> sample_order;                    // as in the file
  std::map<std::string, std::vector<ResultBox>> boxes;      // by sample token
};

// Reads and validates a results file; errors name the file, sample token, box index and field.
DetectionResults read_detection_results(const std::string& path);
void write_detection_results(const std::string& path, const DetectionResults& results);

// metrics.json's layout: {"split", "nusc_detection": {CLASS: {"AP@0.5", ..., "AP"}},
// "system": {CLASS: {"AP@IoU0.1", "AP@IoU0.5", "max_recall@IoU0.1", "max_recall@IoU0.5"}}} plus
// counts under "counts".
nlohmann::ordered_json evaluate_detection_results(const NuScenes& ns, const std::string& split, const std::vector<Row>& scenes,
                                                  const DetectionResults& results, const DetectionEvalConfig& config = {});

// {"AP@IoU0.1", "max_recall@IoU0.1", ...} of predictions against ground truth (BEV-IoU matching).
nlohmann::ordered_json system_metrics(const std::vector<ScoredBox>& predictions, const std::vector<ScoredBox>& ground_truth,
                                      const std::vector<double>& iou_thresholds);

// The paper's Table 1 (and the system columns of Table 3) as text.
std::string format_detection_table(const nlohmann::ordered_json& metrics, const std::string& method);

}  // namespace pnp
