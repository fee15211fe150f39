// Decoding the detection header; see detection.h.
#include "pnpnet/detection.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "autograd/error.h"

namespace pnp {

DetectionGrid DetectionGrid::from_voxels(const VoxelGridConfig& v, int64_t downsample) {
  DetectionGrid g;
  g.x_min = v.x_min;
  g.y_min = v.y_min;
  g.cell_x = v.voxel_x * double(downsample);
  g.cell_y = v.voxel_y * double(downsample);
  g.rows = v.rows() / downsample;
  g.columns = v.columns() / downsample;
  return g;
}

template <class T>
Detection decode_cell(const Tensor<T>& header, const DetectionGrid& grid, int32_t class_index, int64_t row, int64_t column) {
  const int64_t pixels = grid.rows * grid.columns, p = row * grid.columns + column;
  PNP_CHECK(row >= 0 && row < grid.rows && column >= 0 && column < grid.columns, "decode_cell: cell (", row, ", ", column,
            ") is outside the ", grid.rows, " x ", grid.columns, " grid");
  const T* ch = header.data() + int64_t(class_index) * (kBoxParams + 1) * pixels;
  Detection d;
  d.class_index = class_index;
  d.row = row;
  d.column = column;
  d.box.x = grid.centre_x(column) + double(ch[p]) * grid.cell_x;
  d.box.y = grid.centre_y(row) + double(ch[pixels + p]) * grid.cell_y;
  d.box.width = std::exp(std::clamp(double(ch[2 * pixels + p]), -5.0, 5.0));
  d.box.length = std::exp(std::clamp(double(ch[3 * pixels + p]), -5.0, 5.0));
  d.box.yaw = std::atan2(double(ch[4 * pixels + p]), double(ch[5 * pixels + p]));
  d.score = 1.0 / (1.0 + std::exp(-double(ch[kBoxParams * pixels + p])));
  return d;
}

template <class T>
std::vector<Detection> decode_detections(const Tensor<T>& header, const DetectionGrid& grid, const DecodeConfig& config) {
  PNP_CHECK(header.dim() == 4 && header.size(0) == 1 && header.size(1) % (kBoxParams + 1) == 0,
            "decode_detections: header must be [1, 7 C, H, W], got ", shape_str(header.shape()));
  PNP_CHECK(header.size(2) == grid.rows && header.size(3) == grid.columns, "decode_detections: header ", shape_str(header.shape()),
            " does not match the grid ", grid.rows, " x ", grid.columns);
  const int64_t classes = header.size(1) / (kBoxParams + 1), pixels = grid.rows * grid.columns;
  const T* h = header.data();
  std::vector<Detection> out;
  for (int64_t c = 0; c < classes; ++c) {
    const T* ch = h + c * (kBoxParams + 1) * pixels;
    const double logit_threshold = std::log(config.score_threshold / (1 - config.score_threshold));
    std::vector<int64_t> cells;
    for (int64_t p = 0; p < pixels; ++p)
      if (ch[kBoxParams * pixels + p] > logit_threshold) cells.push_back(p);
    std::stable_sort(cells.begin(), cells.end(),
                     [&](int64_t a, int64_t b) { return ch[kBoxParams * pixels + a] > ch[kBoxParams * pixels + b]; });
    if (int64_t(cells.size()) > config.top_k) cells.resize(size_t(config.top_k));
    std::vector<Detection> candidates;
    std::vector<BevBox> boxes;
    std::vector<double> scores;
    for (int64_t p : cells) {
      const Detection d = decode_cell(header, grid, int32_t(c), p / grid.columns, p % grid.columns);
      candidates.push_back(d);
      boxes.push_back(d.box);
      scores.push_back(d.score);
    }
    for (int64_t k : rotated_nms(boxes, scores, config.nms_iou, config.max_per_class)) out.push_back(candidates[size_t(k)]);
  }
  return out;
}

template Detection decode_cell(const Tensor<float>&, const DetectionGrid&, int32_t, int64_t, int64_t);
template Detection decode_cell(const Tensor<double>&, const DetectionGrid&, int32_t, int64_t, int64_t);
template std::vector<Detection> decode_detections(const Tensor<float>&, const DetectionGrid&, const DecodeConfig&);
template std::vector<Detection> decode_detections(const Tensor<double>&, const DetectionGrid&, const DecodeConfig&);

}  // namespace pnp
