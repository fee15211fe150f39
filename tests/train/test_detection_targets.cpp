// Detection targets (Appendix B's IoU rule with hand-worked IoUs), decoding the targets back into
// the boxes, the hard-negative loss, and a tiny detector overfitting one synthetic clip.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "autograd/autograd.h"
#include "data/clips.h"
#include "data/synth/dataset_writer.h"
#include "layers/optim.h"
#include "pnpnet/backbone.h"
#include "train/detection_targets.h"

using namespace pnp;
namespace fs = std::filesystem;

namespace {

DetectionGrid small_grid() {
  DetectionGrid g;
  g.x_min = -10, g.y_min = -10, g.cell_x = 0.625, g.cell_y = 0.625, g.rows = 32, g.columns = 32;
  return g;
}

BoxLabel car(double x, double y, double yaw, bool points = true) {
  BoxLabel b;
  b.x = x, b.y = y, b.width = 1.9, b.length = 4.5, b.height = 1.6, b.yaw = yaw;
  b.class_index = 0, b.in_range = true, b.has_points = points, b.num_lidar_pts = points ? 50 : 0;
  return b;
}

int8_t label_at(const DetectionTargets& t, const DetectionGrid& g, double x, double y) {
  const int64_t c = int64_t(std::floor((x - g.x_min) / g.cell_x)), r = int64_t(std::floor((y - g.y_min) / g.cell_y));
  return t.label[size_t(r * g.columns + c)];
}

}  // namespace

TEST(DetectionTargets, IouRuleAroundABox) {
  const DetectionGrid g = small_grid();
  // A car exactly on the centre of cell (row 16, col 16): x = y = 0.3125.
  const DetectionTargets t = make_detection_targets({car(0.3125, 0.3125, 0)}, g, 1);
  EXPECT_EQ(t.positives, 1);
  EXPECT_EQ(label_at(t, g, 0.3125, 0.3125), 1);
  // One cell along the length: IoU (4.5 - 0.625) / (4.5 + 0.625) = 0.756 -> ignored.
  EXPECT_EQ(label_at(t, g, 0.3125 + 0.625, 0.3125), -1);
  // One cell across: (1.9 - 0.625) / (1.9 + 0.625) = 0.505 -> ignored; two across: 0.21 -> negative.
  EXPECT_EQ(label_at(t, g, 0.3125, 0.3125 + 0.625), -1);
  EXPECT_EQ(label_at(t, g, 0.3125, 0.3125 + 1.25), 0);
  EXPECT_EQ(label_at(t, g, 5, 5), 0);
  // The regression target of the positive: zero offset, log sizes, heading 0.
  const float* reg = &t.regression[size_t((16 * g.columns + 16) * kBoxParams)];
  EXPECT_NEAR(reg[0], 0, 1e-6);
  EXPECT_NEAR(reg[2], std::log(1.9), 1e-6);
  EXPECT_NEAR(reg[3], std::log(4.5), 1e-6);
  EXPECT_NEAR(reg[5], 1.0, 1e-6);
}

TEST(DetectionTargets, BestCellAndIgnoredBoxes) {
  const DetectionGrid g = small_grid();
  // Centre 0.3 m off a cell centre across the car: no cell reaches IoU 0.9; the best one is positive.
  TargetConfig strict;
  strict.best_cell_positive = false;
  EXPECT_EQ(make_detection_targets({car(0.3125, 0.6125, 0)}, g, 1, strict).positives, 0);
  const DetectionTargets t = make_detection_targets({car(0.3125, 0.6125, 0)}, g, 1);
  EXPECT_EQ(t.positives, 1);
  EXPECT_EQ(label_at(t, g, 0.3125, 0.6125), 1);
  // A car without points: its cells are ignored, never negative or positive.
  const DetectionTargets e = make_detection_targets({car(0.3125, 0.3125, 0, false)}, g, 1);
  EXPECT_EQ(e.positives, 0);
  EXPECT_EQ(label_at(e, g, 0.3125, 0.3125), -1);
  // A label of another class is not a target.
  BoxLabel other = car(0.3125, 0.3125, 0);
  other.class_index = -1;
  EXPECT_EQ(make_detection_targets({other}, g, 1).positives, 0);
}

TEST(DetectionTargets, DecodingTheTargetsGivesTheBoxesBack) {
  const DetectionGrid g = small_grid();
  const std::vector<BoxLabel> cars = {car(0.3125, 0.3125, 0.4), car(-5.1, 3.3, -2.0), car(6.0, -6.2, 3.0)};
  const DetectionTargets t = make_detection_targets(cars, g, 1);
  EXPECT_EQ(t.positives, 3);
  const int64_t pixels = g.rows * g.columns;
  Tensor<float> header = Tensor<float>::zeros({1, 7, g.rows, g.columns});
  for (int64_t p = 0; p < pixels; ++p) {
    header.data()[6 * pixels + p] = t.label[size_t(p)] == 1 ? 8.f : -8.f;
    for (int k = 0; k < 6; ++k) header.data()[k * pixels + p] = t.regression[size_t(p * 6 + k)];
  }
  const std::vector<Detection> d = decode_detections(header, g, DecodeConfig{});
  ASSERT_EQ(d.size(), 3u);
  for (const Detection& det : d) {
    const BoxLabel* nearest = &cars[0];
    for (const BoxLabel& c : cars)
      if (std::hypot(c.x - det.box.x, c.y - det.box.y) < std::hypot(nearest->x - det.box.x, nearest->y - det.box.y)) nearest = &c;
    EXPECT_LT(std::hypot(nearest->x - det.box.x, nearest->y - det.box.y), 1e-5);
    EXPECT_NEAR(det.box.length, nearest->length, 1e-5);
    EXPECT_NEAR(std::remainder(det.box.yaw - nearest->yaw, 2 * M_PI), 0, 1e-5);
    EXPECT_NEAR(det.score, 1 / (1 + std::exp(-8.0)), 1e-9);
  }
}

TEST(DetectionLoss, HardNegativesAndTerms) {
  const DetectionGrid g = small_grid();
  const DetectionTargets t = make_detection_targets({car(0.3125, 0.3125, 0)}, g, 1);
  Rng rng(1);
  Var<float> header = Var<float>::parameter(Tensor<float>::normal({1, 7, g.rows, g.columns}, rng, 0, 0.1f));
  DetectionLossConfig config;
  config.min_negatives = 10;
  config.negative_ratio = 3.0;
  const DetectionLoss loss = detection_loss(header, t, config);
  EXPECT_EQ(loss.positives, 1);
  EXPECT_EQ(loss.negatives, 10);
  EXPECT_GT(loss.classification.value().data()[0], 0);
  EXPECT_GT(loss.regression.value().data()[0], 0);
  loss.total.backward();
  // Only the positive's box terms and the selected cells' logits get gradients.
  int64_t logit_grads = 0, box_grads = 0;
  const int64_t pixels = g.rows * g.columns;
  for (int64_t p = 0; p < pixels; ++p) {
    logit_grads += header.grad().data()[6 * pixels + p] != 0;
    for (int k = 0; k < 6; ++k) box_grads += header.grad().data()[k * pixels + p] != 0;
  }
  EXPECT_EQ(logit_grads, 11);
  EXPECT_EQ(box_grads, 6);
}

TEST(DetectionTraining, ATinyModelOverfitsOneClip) {
  const std::string root = (fs::temp_directory_path() / ("pnp_overfit_" + std::to_string(::getpid()))).string();
  fs::remove_all(root);
  synth::SynthOptions o;
  o.out = root, o.scenes = 1, o.seed = 2, o.scene_seconds = 2, o.quiet = true;
  synth::write_synthetic_dataset(o);
  const NuScenes ns(root, "v1.0-synth");
  const DatasetIndex index(ns, {0});
  LoaderConfig lc;
  lc.voxels.x_min = lc.voxels.y_min = -20, lc.voxels.x_max = lc.voxels.y_max = 20;
  lc.voxels.voxel_x = lc.voxels.voxel_y = 0.3125, lc.voxels.voxel_z = 1.0;
  lc.voxels.sweeps = lc.sweeps.sweeps = 2;
  lc.labels.x_min = lc.labels.y_min = -20, lc.labels.x_max = lc.labels.y_max = 20;
  const FrameLoader loader(ns, index, lc);
  const Clip clip = loader.load(ClipSpec{0, 2, 3, {}});  // a clip of 3 consecutive frames, one backward over all of them
  const DetectionGrid grid = DetectionGrid::from_voxels(lc.voxels);
  std::vector<DetectionTargets> targets;
  for (const ClipFrame& f : clip.frames) {
    targets.push_back(make_detection_targets(f.labels, grid, 1));
    ASSERT_GT(targets.back().positives, 3);
  }

  Rng rng(4);
  BackboneConfig bc;
  bc.input_channels = lc.voxels.channels();
  bc.stem_channels = {16, 16, 32};
  bc.scale_channels = {32, 32, 32};
  bc.cross_scale_modules = 1;
  bc.output_channels = 32;
  bc.norm_groups = 4;
  HeaderConfig hc;
  hc.layers = 2, hc.channels = 32, hc.norm_groups = 4;
  Backbone<float> backbone(bc, rng);
  DetectionHeader<float> header(32, hc, rng);
  auto params = backbone.named_parameters();
  for (auto& p : header.named_parameters()) params.push_back({"header." + p.first, p.second});
  Adam<float> adam(params, AdamOptions(5e-3));
  double first = 0, last = 0;
  for (int step = 0; step < 300; ++step) {
    adam.zero_grad();
    Var<float> total;
    for (size_t k = 0; k < clip.frames.size(); ++k) {
      const DetectionLoss loss = detection_loss(header.forward(backbone.forward(clip.frames[k].voxels)), targets[k]);
      total = total.defined() ? total + loss.total : loss.total;
    }
    last = total.value().data()[0] / double(clip.frames.size());
    if (step == 0) first = last;
    total.backward();
    adam.step();
  }
  // Measured: ~124 -> ~1.4 (1.1%) a frame; the remainder is the 2000 mined negatives' cross-entropy.
  EXPECT_LT(last, 0.02 * first) << "loss " << first << " -> " << last;
  fs::remove_all(root);
}
