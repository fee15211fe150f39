// Clips: the augmentation moves points and boxes alike, the sampler is deterministic by
// (seed, clip index), the background loader yields what the loader builds, and the HDF5 frame
// cache gives the same frames as the raw sweeps.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>

#include "autograd/error.h"
#include "data/clips.h"
#include "data/splits.h"
#include "data/synth/dataset_writer.h"

using namespace pnp;
namespace fs = std::filesystem;

namespace {

// Removes a generated dataset when the test process ends.
struct RemoveAtExit {
  std::string path;
  ~RemoveAtExit() { fs::remove_all(path); }
};

const std::string& dataset() {
  static const std::string root = [] {
    const std::string r = (fs::temp_directory_path() / ("pnp_clips_test_" + std::to_string(::getpid()))).string();
    fs::remove_all(r);
    synth::SynthOptions o;
    o.out = r;
    o.scenes = 2;
    o.seed = 3;
    o.scene_seconds = 3;
    o.quiet = true;
    synth::write_synthetic_dataset(o);
    return r;
  }();
  static const RemoveAtExit cleanup{root};
  return root;
}

bool inside(const BoxLabel& b, const float* p, double margin) {
  const double c = std::cos(b.yaw), s = std::sin(b.yaw);
  const double dx = p[0] - b.x, dy = p[1] - b.y;
  return std::abs(c * dx + s * dy) <= b.length / 2 + margin && std::abs(-s * dx + c * dy) <= b.width / 2 + margin &&
         std::abs(p[2] - b.z) <= b.height / 2 + margin;
}

}  // namespace

TEST(Augmentation, MovesPointsAndBoxesAlike) {
  Rng rng(5);
  AugmentConfig config;
  for (int trial = 0; trial < 20; ++trial) {
    const Augmentation a = Augmentation::sample(rng, config);
    EXPECT_GE(a.scale, 0.95);
    EXPECT_LE(a.scale, 1.05);
    EXPECT_LE(std::abs(a.rotation), M_PI / 4);
    EXPECT_LE(std::abs(a.tx), 1.0);
    EXPECT_LE(std::abs(a.tz), 0.2);
    BoxLabel b;
    b.x = 10, b.y = -4, b.z = 0.8, b.width = 1.9, b.length = 4.6, b.height = 1.6, b.yaw = 0.7, b.vx = 3, b.vy = 1;
    // Points at the box's corners (shrunk a little) and centre stay inside the moved box.
    Tensor<float> pts = Tensor<float>::empty({5, 3});
    const double c = std::cos(b.yaw), s = std::sin(b.yaw);
    const double local[5][2] = {{2.2, 0.9}, {2.2, -0.9}, {-2.2, -0.9}, {-2.2, 0.9}, {0, 0}};
    for (int k = 0; k < 5; ++k) {
      pts.data()[k * 3] = float(b.x + c * local[k][0] - s * local[k][1]);
      pts.data()[k * 3 + 1] = float(b.y + s * local[k][0] + c * local[k][1]);
      pts.data()[k * 3 + 2] = float(b.z + 0.7);
    }
    // The velocity is a difference of positions: moving a point by v must match the moved velocity.
    Tensor<float> moved = Tensor<float>::empty({2, 3});
    const float start[6] = {float(b.x), float(b.y), 0.f, float(b.x + b.vx), float(b.y + b.vy), 0.f};
    std::copy(start, start + 6, moved.data());
    a.apply_points(pts);
    a.apply_points(moved);
    a.apply_box(b);
    for (int k = 0; k < 5; ++k) EXPECT_TRUE(inside(b, pts.data() + k * 3, 1e-4)) << "trial " << trial << " point " << k;
    EXPECT_NEAR(moved.data()[3] - moved.data()[0], b.vx, 1e-4);
    EXPECT_NEAR(moved.data()[4] - moved.data()[1], b.vy, 1e-4);
    EXPECT_NEAR(b.length, 4.6 * a.scale, 1e-12);
  }
  AugmentConfig off;
  off.enabled = false;
  EXPECT_TRUE(Augmentation::sample(rng, off).is_identity());
}

TEST(Clips, SamplerIsDeterministicBySeedAndIndex) {
  const NuScenes ns(dataset(), "v1.0-synth");
  const DatasetIndex index(ns, {0, 1});
  const ClipSampler a(index, 4, 11, AugmentConfig{}), b(index, 4, 11, AugmentConfig{}), c(index, 4, 12, AugmentConfig{});
  EXPECT_EQ(a.start_count(), 2 * (int64_t(index.scenes[0].frames.size()) - 3));
  int differs = 0;
  std::vector<int> scene_hits(2, 0);
  for (int64_t i = 0; i < 50; ++i) {
    const ClipSpec x = a.spec(i), y = b.spec(i), z = c.spec(i);
    EXPECT_EQ(x.scene, y.scene);
    EXPECT_EQ(x.start, y.start);
    EXPECT_EQ(x.augmentation.rotation, y.augmentation.rotation);
    differs += x.scene != z.scene || x.start != z.start || x.augmentation.rotation != z.augmentation.rotation;
    EXPECT_LE(x.start + 4, int32_t(index.scenes[size_t(x.scene)].frames.size()));
    ++scene_hits[size_t(x.scene)];
  }
  EXPECT_GT(differs, 40);
  EXPECT_GT(scene_hits[0], 5);
  EXPECT_GT(scene_hits[1], 5);
  const std::vector<ClipSpec> seq = sequential_clips(index);
  ASSERT_EQ(seq.size(), 2u);
  EXPECT_EQ(seq[1].length, int32_t(index.scenes[1].frames.size()));
  EXPECT_TRUE(seq[0].augmentation.is_identity());
}

TEST(Clips, OneAugmentationPerClipKeepsLabelsOnTheirPoints) {
  const NuScenes ns(dataset(), "v1.0-synth");
  const DatasetIndex index(ns, {0});
  LoaderConfig config;
  const FrameLoader loader(ns, index, config);
  ClipSpec spec{0, 2, 3, {}};
  spec.augmentation.rotation = 0.6;
  spec.augmentation.flip = true;
  spec.augmentation.scale = 1.04;
  spec.augmentation.tx = 0.7;
  const Clip clip = loader.load(spec);
  ASSERT_EQ(clip.frames.size(), 3u);
  const Clip plain = loader.load(ClipSpec{0, 2, 3, {}});
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(clip.frames[k].frame_index, int32_t(2 + k));
    ASSERT_EQ(clip.frames[k].labels.size(), plain.frames[k].labels.size());
    // Augmented labels = the augmentation applied to the plain labels, in every frame of the clip.
    for (size_t i = 0; i < clip.frames[k].labels.size(); ++i) {
      BoxLabel expected = plain.frames[k].labels[i];
      spec.augmentation.apply_box(expected);
      EXPECT_NEAR(clip.frames[k].labels[i].x, expected.x, 1e-9);
      EXPECT_NEAR(clip.frames[k].labels[i].yaw, expected.yaw, 1e-9);
    }
    EXPECT_EQ(clip.frames[k].points, plain.frames[k].points);
    EXPECT_GT(clip.frames[k].voxels.cells.numel(), 1000);
  }
}

TEST(Clips, BackgroundLoaderAndCacheGiveTheSameFrames) {
  const NuScenes ns(dataset(), "v1.0-synth");
  const DatasetIndex index(ns, split_scenes(ns, "synth_train"));
  const std::string cache = dataset() + "/cache.h5";
  write_frame_cache(ns, index, SweepConfig{}, cache, true);
  LoaderConfig raw_config, cache_config;
  cache_config.cache_path = cache;
  const FrameLoader raw(ns, index, raw_config), cached(ns, index, cache_config);
  const ClipSampler sampler(index, 2, 9, AugmentConfig{});
  BackgroundLoader background(
      cached, [&](int64_t i) { return sampler.spec(i); }, 4);
  int64_t clips = 0;
  while (auto clip = background.next()) {
    const Clip direct = raw.load(sampler.spec(clips));
    ASSERT_EQ(clip->frames.size(), direct.frames.size());
    for (size_t k = 0; k < direct.frames.size(); ++k) {
      EXPECT_EQ(clip->frames[k].points, direct.frames[k].points);
      ASSERT_EQ(clip->frames[k].voxels.cells.numel(), direct.frames[k].voxels.cells.numel());
      EXPECT_TRUE(std::equal(direct.frames[k].voxels.cells.data(),
                             direct.frames[k].voxels.cells.data() + direct.frames[k].voxels.cells.numel(),
                             clip->frames[k].voxels.cells.data()));
    }
    ++clips;
  }
  EXPECT_EQ(clips, 4);
  // A cache built with other settings is refused with a message saying what to do.
  LoaderConfig wrong = cache_config;
  wrong.sweeps.sweeps = wrong.voxels.sweeps = 5;
  try {
    FrameLoader bad(ns, index, wrong);
    ADD_FAILURE() << "a cache with other sweep settings was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("rebuild it with pnp_data prepare"), std::string::npos) << e.what();
  }
}
