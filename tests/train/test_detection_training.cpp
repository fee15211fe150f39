// A tiny detector overfits one synthetic clip of 3 frames (one backward a clip): the detection
// targets, loss, backbone and header learn together. Seconds: labelled slow.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "autograd/autograd.h"
#include "data/clips.h"
#include "data/synth/dataset_writer.h"
#include "layers/optim.h"
#include "pnpnet/backbone.h"
#include "train/detection_targets.h"

using namespace pnp;
namespace fs = std::filesystem;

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
  bc.stem_channels = {16, 16};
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
      const DetectionLoss<float> loss = detection_loss(header.forward(backbone.forward(clip.frames[k].voxels)), targets[k]);
      total = total.defined() ? total + loss.total : loss.total;
    }
    last = total.item() / double(clip.frames.size());
    if (step == 0) first = last;
    total.backward();
    adam.step();
  }
  // Measured with the earlier backbone (a stride-4 1/4 -> 1/16 branch): ~124 -> ~1.4 (1.1%) a frame;
  // the remainder is the 2000 mined negatives' cross-entropy.
  EXPECT_LT(last, 0.02 * first) << "loss " << first << " -> " << last;
  fs::remove_all(root);
}
