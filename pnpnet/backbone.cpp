// The backbone and the detection header; see backbone.h.
#include "pnpnet/backbone.h"

#include <cmath>

#include "autograd/error.h"
#include "autograd/ops/channels_last.h"
#include "autograd/ops/elementwise.h"
#include "autograd/ops/pool.h"
#include "pnpnet/sparse_input.h"

namespace pnp {

namespace {

void check_groups(int64_t groups, int64_t channels, const char* field) {
  PNP_CHECK(groups >= 0, field, ": norm_groups must be >= 0");
  PNP_CHECK(groups == 0 || channels % groups == 0, field, ": ", channels, " channels are not divisible by norm_groups = ", groups);
}

}  // namespace

void BackboneConfig::validate() const {
  PNP_CHECK(input_channels > 0, "backbone.input_channels must be > 0");
  for (int64_t c : stem_channels) PNP_CHECK(c > 0, "backbone.stem_channels must be > 0");
  for (int64_t c : scale_channels) PNP_CHECK(c > 0, "backbone.scale_channels must be > 0");
  PNP_CHECK(cross_scale_modules >= 0, "backbone.cross_scale_modules must be >= 0");
  PNP_CHECK(output_channels > 0, "backbone.output_channels must be > 0");
  for (int64_t c : stem_channels) check_groups(norm_groups, c, "backbone.stem_channels");
  for (int64_t c : scale_channels) check_groups(norm_groups, c, "backbone.scale_channels");
  check_groups(norm_groups, output_channels, "backbone.output_channels");
}

void HeaderConfig::validate() const {
  PNP_CHECK(layers >= 0 && channels > 0 && classes > 0, "header: layers >= 0, channels > 0 and classes > 0 required");
  check_groups(norm_groups, channels, "header.channels");
}

template <class T>
ConvBlock<T>::ConvBlock(int64_t in, int64_t out, int64_t kernel, int64_t stride, int64_t norm_groups, bool relu, Rng& rng) : relu_(relu) {
  conv_ = this->register_module(
      "conv",
      std::make_shared<Conv2d<T>>(Conv2dLayerOptions(in, out, kernel).stride(stride).padding(kernel / 2).bias(norm_groups == 0), &rng));
  if (norm_groups > 0) norm_ = this->register_module("norm", std::make_shared<GroupNorm<T>>(GroupNormOptions(norm_groups, out)));
}

template <class T>
Var<T> ConvBlock<T>::forward(const Var<T>& x) {
  Var<T> y = conv_->forward_nhwc(x);                // [1, H / stride, W / stride, out]
  if (norm_) return norm_->forward_nhwc(y, relu_);  // the ReLU fused into the norm
  return relu_ ? relu(y) : y;
}

template <class T>
CrossScaleModule<T>::CrossScaleModule(const std::array<int64_t, 3>& c, int64_t norm_groups, Rng& rng) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const std::string name = {'t', char('0' + i), char('0' + j)};  // "t01": to scale 0 from scale 1
      const int64_t from = c[size_t(j)], to = c[size_t(i)];
      std::shared_ptr<Layer<T>> t;
      if (j >= i) {
        t = std::make_shared<ConvBlock<T>>(from, to, j > i ? 1 : 3, 1, norm_groups, false, rng);
      } else {  // i - j stride-2 convs: "t20.0" (c_j -> c_j, ReLU), "t20.1" (c_j -> c_i)
        auto steps = std::make_shared<Sequential<T>>();
        for (int k = j; k < i; ++k)
          steps->push_back(std::make_shared<ConvBlock<T>>(from, k + 1 == i ? to : from, 3, 2, norm_groups, k + 1 < i, rng));
        t = steps;
      }
      transforms_[size_t(i)][size_t(j)] = this->register_module(name, t);
    }
}

template <class T>
std::array<Var<T>, 3> CrossScaleModule<T>::forward(const std::array<Var<T>, 3>& x) {
  std::array<Var<T>, 3> out;
  for (int i = 0; i < 3; ++i) {
    std::vector<Var<T>> terms = {x[size_t(i)]};  // the residual, then T_i0, T_i1, T_i2
    for (int j = 0; j < 3; ++j) {
      Var<T> t = transforms_[size_t(i)][size_t(j)]->forward(x[size_t(j)]);  // [1, H_i, W_i, c_i] (j <= i) or [1, H_j, W_j, c_i]
      if (j > i) t = upsample_nearest_nhwc(t, int64_t(1) << (j - i));       // [1, H_i, W_i, c_i]
      terms.push_back(t);
    }
    out[size_t(i)] = add_n_relu(terms);  // relu(x_i + T_i0 + T_i1 + T_i2) in one pass
  }
  return out;
}

template <class T>
Backbone<T>::Backbone(const BackboneConfig& config, Rng& rng) : config_(config) {
  config.validate();
  const auto& s = config.stem_channels;
  const auto& c = config.scale_channels;
  first_ = this->register_module("stem1", std::make_shared<SparseInputConv<T>>(config.input_channels, s[0], 3, 2, rng));
  if (config.norm_groups > 0)
    first_norm_ = this->register_module("stem1_norm", std::make_shared<GroupNorm<T>>(GroupNormOptions(config.norm_groups, s[0])));
  stem2_ = this->register_module("stem2", std::make_shared<ConvBlock<T>>(s[0], s[1], 3, 1, config.norm_groups, true, rng));
  stem3_ = this->register_module("stem3", std::make_shared<ConvBlock<T>>(s[1], c[0], 3, 2, config.norm_groups, true, rng));  // the 1/4 map
  down1_ = this->register_module("down1", std::make_shared<ConvBlock<T>>(c[0], c[1], 3, 2, config.norm_groups, true, rng));
  down2_ = this->register_module("down2", std::make_shared<ConvBlock<T>>(c[1], c[2], 3, 2, config.norm_groups, true, rng));
  for (int64_t m = 0; m < config.cross_scale_modules; ++m)
    modules_.push_back(
        this->register_module("cross" + std::to_string(m), std::make_shared<CrossScaleModule<T>>(c, config.norm_groups, rng)));
  for (int i = 0; i < 3; ++i)
    laterals_[size_t(i)] = this->register_module(
        "lateral" + std::to_string(i), std::make_shared<Conv2d<T>>(Conv2dLayerOptions(c[size_t(i)], config.output_channels, 1), &rng));
  fpn_out_ = this->register_module(
      "fpn_out", std::make_shared<ConvBlock<T>>(config.output_channels, config.output_channels, 3, 1, config.norm_groups, true, rng));
}

template <class T>
Var<T> Backbone<T>::after_first(const Var<T>& first) {
  Var<T> x = first_norm_ ? first_norm_->forward_nhwc(first, true) : relu(first);  // [1, H/2, W/2, s0]
  x = stem2_->forward(x);                                                         // [1, H/2, W/2, s1]
  std::array<Var<T>, 3> scales;
  scales[0] = stem3_->forward(x);          // [1, H/4, W/4, c0]
  scales[1] = down1_->forward(scales[0]);  // [1, H/8, W/8, c1]
  scales[2] = down2_->forward(scales[1]);  // [1, H/16, W/16, c2]
  for (auto& m : modules_) scales = m->forward(scales);
  Var<T> p = laterals_[2]->forward_nhwc(scales[2]);                         // [1, H/16, W/16, out]
  p = laterals_[1]->forward_nhwc(scales[1]) + upsample_nearest_nhwc(p, 2);  // [1, H/8, W/8, out]
  p = laterals_[0]->forward_nhwc(scales[0]) + upsample_nearest_nhwc(p, 2);  // [1, H/4, W/4, out]
  return fpn_out_->forward(p);
}

template <class T>
Var<T> Backbone<T>::forward_nhwc(const OccupiedVoxels& voxels) {
  PNP_CHECK(voxels.channels == config_.input_channels, "Backbone: the voxels have ", voxels.channels, " channels, the config ",
            config_.input_channels);
  PNP_CHECK(voxels.rows % 16 == 0 && voxels.columns % 16 == 0, "Backbone: the grid (", voxels.rows, " x ", voxels.columns,
            ") must be divisible by 16 (three scales below the 1/4 map)");
  return after_first(first_->forward_nhwc(voxels));
}

template <class T>
Var<T> Backbone<T>::forward(const OccupiedVoxels& voxels) {
  return nhwc_to_nchw(forward_nhwc(voxels));
}

template <class T>
Var<T> Backbone<T>::forward_dense(const Var<T>& occupancy) {
  return nhwc_to_nchw(after_first(nchw_to_nhwc(first_->forward_dense(occupancy))));
}

template <class T>
DetectionHeader<T>::DetectionHeader(int64_t in_channels, const HeaderConfig& config, Rng& rng, int64_t outputs_per_class) {
  config.validate();
  int64_t in = in_channels;
  for (int64_t l = 0; l < config.layers; ++l) {
    layers_.push_back(this->register_module("conv" + std::to_string(l),
                                            std::make_shared<ConvBlock<T>>(in, config.channels, 3, 1, config.norm_groups, true, rng)));
    in = config.channels;
  }
  output_ =
      this->register_module("output", std::make_shared<Conv2d<T>>(Conv2dLayerOptions(in, outputs_per_class * config.classes, 1), &rng));
}

template <class T>
Var<T> DetectionHeader<T>::forward_nhwc(const Var<T>& features) {
  Var<T> x = features;
  for (auto& l : layers_) x = l->forward(x);      // [1, H, W, channels]
  return nhwc_to_nchw(output_->forward_nhwc(x));  // [1, outputs_per_class C, H, W]
}

template <class T>
Var<T> DetectionHeader<T>::forward(const Var<T>& features) {
  return forward_nhwc(nchw_to_nhwc(features));
}

template <class T>
Detector<T>::Detector(const BackboneConfig& backbone, const HeaderConfig& header, Rng& rng) {
  backbone_ = this->register_module("backbone", std::make_shared<Backbone<T>>(backbone, rng));
  header_ = this->register_module("header", std::make_shared<DetectionHeader<T>>(backbone.output_channels, header, rng));
}

template <class T>
Var<T> Detector<T>::forward(const OccupiedVoxels& voxels) {
  return header_->forward_nhwc(backbone_->forward_nhwc(voxels));
}

template <class T>
DetectorOutput<T> Detector<T>::forward_with_features(const OccupiedVoxels& voxels, bool backbone_on_tape) {
  DetectorOutput<T> out;
  if (backbone_on_tape) {
    out.features = backbone_->forward_nhwc(voxels);
  } else {
    NoGradGuard detached;
    out.features = backbone_->forward_nhwc(voxels);
  }
  out.header = header_->forward_nhwc(out.features);
  return out;
}

template class Detector<float>;
template class Detector<double>;
template class ConvBlock<float>;
template class ConvBlock<double>;
template class CrossScaleModule<float>;
template class CrossScaleModule<double>;
template class Backbone<float>;
template class Backbone<double>;
template class DetectionHeader<float>;
template class DetectionHeader<double>;

}  // namespace pnp
