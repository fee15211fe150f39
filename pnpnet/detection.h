// The detection header's output, cell by cell, and its decoding into boxes.
// The header gives (6 + 1) x C channels on the 1/4-resolution grid; for class c, channels 7c .. 7c+6:
//   dx, dy   centre offset from the cell centre, in cells:  x = x_c + dx * cell_x, y = y_c + dy * cell_y
//   lw, ll   log of the width and length in metres:          w = exp(lw), l = exp(ll)
//   s, k     sin and cos of the heading:                     yaw = atan2(s, k)
//   logit    the score:                                      score = sigmoid(logit)
// (Decision: offsets in cells and log sizes keep every regression target near unit scale.)
// Decoding: sigmoid scores above a threshold, the top K, rotated NMS (IoU 0.1), at most N per class.
#pragma once

#include <vector>

#include "autograd/tensor.h"
#include "data/voxelize.h"
#include "pnpnet/box_geometry.h"

namespace pnp {

// The geometry of the output grid: cell (row, col) has its centre at
// x = x_min + (col + 0.5) cell_x, y = y_min + (row + 0.5) cell_y (the voxel grid's convention).
struct DetectionGrid {
  double x_min = -50, y_min = -50, cell_x = 0.625, cell_y = 0.625;
  int64_t rows = 160, columns = 160;
  static DetectionGrid from_voxels(const VoxelGridConfig& voxels, int64_t downsample = 4);
  double centre_x(int64_t col) const { return x_min + (double(col) + 0.5) * cell_x; }
  double centre_y(int64_t row) const { return y_min + (double(row) + 0.5) * cell_y; }
};

constexpr int64_t kBoxParams = 6;  // dx, dy, lw, ll, sin, cos (+ 1 logit per class)

struct DecodeConfig {
  double score_threshold = 0.05;  // decision
  int64_t top_k = 500;            // per class, before NMS (decision)
  double nms_iou = 0.1;           // [0.1]
  int64_t max_per_class = 50;     // [N = 50]
};

struct Detection {
  int32_t class_index = 0;
  BevBox box;
  double score = 0;
  int64_t row = 0, column = 0;  // the cell it came from
};

// The box the header predicts at one cell of one class (before any threshold).
template <class T>
Detection decode_cell(const Tensor<T>& header, const DetectionGrid& grid, int32_t class_index, int64_t row, int64_t column);

// header [1, 7 C, rows, columns] -> detections of every class, best first within each class
// (float in training and evaluation, double in gradient checks of the whole loop).
template <class T>
std::vector<Detection> decode_detections(const Tensor<T>& header, const DetectionGrid& grid, const DecodeConfig& config);

}  // namespace pnp
