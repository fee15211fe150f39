// The backbone on the occupied-voxel list equals the same network on the dense grid, has the
// Appendix A shapes, and every parameter receives a gradient through the header.
#include <gtest/gtest.h>

#include <cmath>

#include "autograd/autograd.h"
#include "common/voxels.h"
#include "pnpnet/backbone.h"

using namespace pnp;
using pnp::testing::random_voxels;

namespace {

BackboneConfig small_config() {
  BackboneConfig c;
  c.input_channels = 6;
  c.stem_channels = {8, 8};
  c.scale_channels = {16, 16, 16};
  c.cross_scale_modules = 2;
  c.output_channels = 16;
  c.norm_groups = 4;
  return c;
}

}  // namespace

TEST(Backbone, SparseInputEqualsDenseAndHasTheQuarterResolution) {
  Rng rng(1);
  Backbone<double> net(small_config(), rng);
  const OccupiedVoxels v = random_voxels(6, 32, 48, 0.05, 2);
  Tensor<float> dense_f = v.dense();
  Tensor<double> dense = Tensor<double>::empty({1, 6, 32, 48});
  for (int64_t i = 0; i < dense.numel(); ++i) dense.data()[i] = dense_f.data()[i];
  const Var<double> a = net.forward(v), b = net.forward_dense(Var<double>(dense));
  EXPECT_EQ(a.shape(), (Shape{1, 16, 8, 12}));
  ASSERT_EQ(a.shape(), b.shape());
  double max_diff = 0;
  for (int64_t i = 0; i < a.numel(); ++i) max_diff = std::max(max_diff, std::abs(a.value().data()[i] - b.value().data()[i]));
  EXPECT_LT(max_diff, 1e-10);
}

TEST(Backbone, EveryParameterGetsAGradientThroughTheHeader) {
  Rng rng(3);
  Backbone<float> net(small_config(), rng);
  HeaderConfig hc;
  hc.layers = 2, hc.channels = 16, hc.classes = 2, hc.norm_groups = 4;
  DetectionHeader<float> header(16, hc, rng);
  const Var<float> out = header.forward(net.forward(random_voxels(6, 32, 32, 0.08, 4)));
  EXPECT_EQ(out.shape(), (Shape{1, 14, 8, 8}));  // (6 + 1) x 2 classes
  sum(out * out).backward();
  int64_t params = 0;
  for (auto& [name, p] : net.named_parameters()) {
    ++params;
    ASSERT_TRUE(p->has_grad()) << name;
    double norm = 0;
    for (int64_t i = 0; i < p->grad().numel(); ++i) norm += std::abs(p->grad().data()[i]);
    EXPECT_GT(norm, 0) << name;
  }
  for (auto& [name, p] : header.named_parameters()) EXPECT_TRUE(p->has_grad()) << name;
  EXPECT_GT(params, 40);
  // PyTorch-style names.
  bool found_first = false, found_cross = false;
  for (auto& [name, p] : net.named_parameters()) {
    found_first |= name == "stem1.weight";
    found_cross |= name == "cross1.t02.conv.weight";
  }
  EXPECT_TRUE(found_first);
  EXPECT_TRUE(found_cross);
}

TEST(Backbone, ConfigErrorsNameTheField) {
  BackboneConfig c = small_config();
  c.norm_groups = 3;
  try {
    c.validate();
    ADD_FAILURE() << "accepted channels not divisible by norm_groups";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("backbone.stem_channels"), std::string::npos) << e.what();
  }
}

TEST(Backbone, EveryCellOfTheQuarterMapReachesTheSixteenthScale) {
  // The 1/4 -> 1/16 branch of a cross-scale module is two stride-2 convs: every cell of the finer
  // map, rows and columns 2 mod 4 included, moves the coarser one (one 3x3 conv at stride 4
  // would never read them).
  Rng rng(6);
  CrossScaleModule<double> module({16, 16, 16}, 0, rng);  // 16 channels: the middle ReLU is never shut in all
  Rng data(7);
  Tensor<double> coarse = Tensor<double>::normal({1, 4, 4, 16}, data);  // channels-last, as the module runs
  coarse.array() += 50.0;                                               // keeps the output ReLU open
  std::array<Var<double>, 3> x = {Var<double>::parameter(Tensor<double>::normal({1, 16, 16, 16}, data)),
                                  Var<double>(Tensor<double>::normal({1, 8, 8, 16}, data)), Var<double>(coarse)};
  const std::array<Var<double>, 3> y = module.forward(x);
  sum(y[2]).backward();
  const Tensor<double>& g = x[0].grad();  // [1, 16 rows, 16 columns, 16 channels]
  for (int64_t r = 0; r < 16; ++r)
    for (int64_t c = 0; c < 16; ++c) {
      double reach = 0;
      for (int64_t k = 0; k < 16; ++k) reach += std::abs(g.data()[(r * 16 + c) * 16 + k]);
      EXPECT_GT(reach, 0) << "cell (" << r << ", " << c << ") of the 1/4 map does not reach the 1/16 map";
    }
  // PyTorch-style names of the two steps.
  bool found = false;
  for (auto& [name, p] : module.named_parameters()) found |= name == "t20.1.conv.weight";
  EXPECT_TRUE(found);
}

TEST(Backbone, TheDetectorAlsoGivesItsBevFeatures) {
  Rng rng(8);
  HeaderConfig hc;
  hc.layers = 1, hc.channels = 16, hc.classes = 1, hc.norm_groups = 4;
  Detector<double> detector(small_config(), hc, rng);
  const OccupiedVoxels v = random_voxels(6, 32, 32, 0.05, 9);
  const DetectorOutput<double> out = detector.forward_with_features(v);
  EXPECT_EQ(out.features.shape(), (Shape{1, 8, 8, 16}));  // channels-last
  const Var<double> header = detector.forward(v);
  ASSERT_EQ(out.header.shape(), header.shape());
  for (int64_t i = 0; i < header.numel(); ++i) EXPECT_EQ(out.header.value()[i], header.value()[i]);
}
