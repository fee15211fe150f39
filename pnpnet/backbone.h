// The detection backbone CNN_bev of PnPNet's Appendix A and the detection header, widths from the
// config:
//   stem: three 3x3 convolutions, strides 2, 1, 2 (down by 4), of stem_channels[0],
//         stem_channels[1] and scale_channels[0] filters; the first is the sparse input layer
//         (pnpnet/sparse_input.h) computed from the occupied voxels;
//   scales: the 1/4 map, and 1/8 and 1/16 maps from stride-2 convolutions;
//   cross-scale modules (x3): every scale receives every scale, x_i <- relu(x_i + sum_j T_ij(x_j)),
//         T_ii a 3x3 conv; T_ij for a finer j is 3x3 stride-2 convs, (i - j) of them (conv,
//         norm, ReLU between; so 1/4 -> 1/16 is two, and every cell of the finer map reaches the
//         coarser one: one 3x3 conv at stride 4 would never read rows and columns 2 mod 4); for a
//         coarser j a 1x1 conv then nearest upsampling by 2^(j-i) (Inception-like branches with
//         a residual; HRNet's exchange units);
//   FPN: 1x1 laterals, top-down nearest upsampling and sums, a 3x3 conv: one 1/4 map of
//         output_channels [128].
//   header: [4] 3x3 convs of [128] filters, then a 1x1 conv to (6 + 1) x C outputs per cell:
//         (dx, dy, log w, log l, sin yaw, cos yaw, score logit) per class (see detection.h).
// Every conv but the last is followed by GroupNorm (norm_groups, 0 = none) and ReLU.
// Everything between the sparse input layer and the header's output runs channels-last
// (Note [Channels-last backbone], autograd/ops/channels_last.h).
// Defaults: the paper's widths (config keys: Note [One home for config defaults], train/config.h).
#pragma once

#include <array>
#include <memory>
#include <vector>

#include "data/voxelize.h"
#include "layers/conv2d.h"
#include "layers/norm.h"
#include "layers/sequential.h"
#include "pnpnet/detection.h"
#include "pnpnet/sparse_input.h"

namespace pnp {

struct BackboneConfig {
  int64_t input_channels = 320;                             // height bins x sweeps (+ map rasters); derived, not a key
  std::array<int64_t, 2> stem_channels = {32, 64};          // the first two stem convs (the third gives scale_channels[0])
  std::array<int64_t, 3> scale_channels = {128, 128, 128};  // at 1/4, 1/8, 1/16 [128]
  int64_t cross_scale_modules = 3;
  int64_t output_channels = 128;
  int64_t norm_groups = 8;
  void validate() const;  // throws naming the field
};

struct HeaderConfig {
  int64_t layers = 4, channels = 128;  // [4 conv layers of 128 filters]
  int64_t classes = 1;                 // derived from model.classes, not a key
  int64_t norm_groups = 8;
  void validate() const;
};

// conv -> GroupNorm -> optional ReLU, channels-last: [N, H, W, in] -> [N, H / stride, W / stride, out].
template <class T>
class ConvBlock : public Layer<T> {
 public:
  ConvBlock(int64_t in, int64_t out, int64_t kernel, int64_t stride, int64_t norm_groups, bool relu, Rng& rng);
  Var<T> forward(const Var<T>& x) override;

 private:
  std::shared_ptr<Conv2d<T>> conv_;
  std::shared_ptr<GroupNorm<T>> norm_;
  bool relu_;
};

// One cross-scale module on the three scales, channels-last: x[i] is [1, H_i, W_i, c_i].
template <class T>
class CrossScaleModule : public Module<T> {
 public:
  CrossScaleModule(const std::array<int64_t, 3>& channels, int64_t norm_groups, Rng& rng);
  std::array<Var<T>, 3> forward(const std::array<Var<T>, 3>& x);

 private:
  std::array<std::array<std::shared_ptr<Layer<T>>, 3>, 3> transforms_;  // [to][from]
};

template <class T>
class Backbone : public Module<T> {
 public:
  Backbone(const BackboneConfig& config, Rng& rng);
  // The occupancy of one frame -> [1, output_channels, rows / 4, columns / 4].
  Var<T> forward(const OccupiedVoxels& voxels);
  // The same, channels-last: [1, rows / 4, columns / 4, output_channels].
  Var<T> forward_nhwc(const OccupiedVoxels& voxels);
  // The same network on a dense [1, C, H, W] input (tests compare the two).
  Var<T> forward_dense(const Var<T>& occupancy);
  const BackboneConfig& config() const { return config_; }
  // Everything after the first convolution, channels-last: its output [1, H/2, W/2,
  // stem_channels[0]] (before its norm) -> [1, H/4, W/4, output_channels] (benchmarks time the
  // network without the sparse input layer with it).
  Var<T> after_first(const Var<T>& first);

 private:
  BackboneConfig config_;
  std::shared_ptr<SparseInputConv<T>> first_;
  std::shared_ptr<GroupNorm<T>> first_norm_;
  std::shared_ptr<ConvBlock<T>> stem2_, stem3_, down1_, down2_, fpn_out_;
  std::vector<std::shared_ptr<CrossScaleModule<T>>> modules_;
  std::array<std::shared_ptr<Conv2d<T>>, 3> laterals_;
};

template <class T>
class DetectionHeader : public Layer<T> {
 public:
  // outputs_per_class: 7 for detection; the w/o-track baseline's forecast header (pnpnet/wo_track.h) has 2 W.
  DetectionHeader(int64_t in_channels, const HeaderConfig& config, Rng& rng, int64_t outputs_per_class = kBoxParams + 1);
  Var<T> forward(const Var<T>& features) override;  // [1, in, H, W] -> [1, outputs_per_class C, H, W]
  Var<T> forward_nhwc(const Var<T>& features);      // [1, H, W, in] -> [1, outputs_per_class C, H, W]

 private:
  std::vector<std::shared_ptr<ConvBlock<T>>> layers_;
  std::shared_ptr<Conv2d<T>> output_;
};

}  // namespace pnp

namespace pnp {

template <class T>
struct DetectorOutput {
  Var<T> features;  // [1, rows / 4, columns / 4, output_channels]: F_bev, channels-last, which tracking samples
  Var<T> header;    // [1, 7 C, rows / 4, columns / 4]
};

// The detector of one frame: backbone + detection header, registered as "backbone" and "header".
template <class T>
class Detector : public Module<T> {
 public:
  Detector(const BackboneConfig& backbone, const HeaderConfig& header, Rng& rng);
  Var<T> forward(const OccupiedVoxels& voxels);  // [1, 7 C, rows / 4, columns / 4]
  // backbone_on_tape false: the backbone pass runs without recording (no gradient reaches it or
  // anything before it), the header still records (train.tape_frames).
  DetectorOutput<T> forward_with_features(const OccupiedVoxels& voxels, bool backbone_on_tape = true);
  Backbone<T>& backbone() { return *backbone_; }
  DetectionHeader<T>& header() { return *header_; }

 private:
  std::shared_ptr<Backbone<T>> backbone_;
  std::shared_ptr<DetectionHeader<T>> header_;
};

}  // namespace pnp
