// pnp_train's trainer: a run writes its folder; a run interrupted and resumed from its checkpoint
// logs exactly the losses of an uninterrupted run; resuming a finished run says so; a diverged
// run (NaN) stops naming the step and the clip and keeps its last good checkpoint. Trains tiny
// models for seconds: labelled slow.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "autograd/error.h"
#include "common/errors.h"
#include "data/synth/dataset_writer.h"
#include "layers/checkpoint.h"
#include "train/trainer.h"

using namespace pnp;
using pnp::testing::error_of;
namespace fs = std::filesystem;

namespace {

struct Workspace {
  std::string root = (fs::temp_directory_path() / ("pnp_trainer_test_" + std::to_string(::getpid()))).string();
  Workspace() {
    fs::remove_all(root);
    synth::SynthOptions o;
    o.out = root + "/data", o.scenes = 2, o.seed = 1, o.scene_seconds = 3, o.quiet = true;
    synth::write_synthetic_dataset(o);
  }
  ~Workspace() { fs::remove_all(root); }
};

const Workspace& workspace() {
  static const Workspace w;
  return w;
}

// A tiny model on a 64 x 64 grid; `edit` changes the JSON before it is written.
std::string write_config(
    const std::string& name, const std::function<void(Json&)>& edit = [](Json&) {}) {
  Json c = Json::parse(R"({
    "data": {"dataroot": "", "version": "v1.0-synth", "train_split": "synth_train", "val_split": "synth_val", "synth_scenes": 0, "sweeps": 2},
    "voxels": {"x_range": [-16.0, 16.0], "y_range": [-16.0, 16.0], "z_range": [-3.0, 5.0], "size": [0.5, 0.5, 1.0]},
    "model": {"backbone": {"stem_channels": [8, 8], "scale_channels": [16, 16, 16], "cross_scale_modules": 1, "output_channels": 16,
                           "norm_groups": 4},
              "header": {"layers": 1, "channels": 16, "norm_groups": 4}},
    "train": {"steps": 6, "log_every": 1, "checkpoint_every": 3, "warmup_steps": 2, "clip_length": 2}
  })");
  c["data"]["dataroot"] = workspace().root + "/data";
  edit(c);
  const std::string path = workspace().root + "/" + name + ".json";
  std::ofstream(path) << c.dump(2);
  return path;
}

std::vector<double> losses(const std::string& run) {
  std::vector<double> out;
  std::ifstream in(run + "/metrics.jsonl");
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) out.push_back(Json::parse(line)["loss"].get<double>());
  return out;
}

}  // namespace

TEST(Trainer, AMissingDatasetIsNamed) {
  const std::string missing_data = write_config("missing_data", [](Json& c) { c["data"]["dataroot"] = "/nonexistent/data"; });
  TrainOptions o;
  o.config_path = missing_data, o.out_dir = workspace().root + "/run_missing", o.quiet = true;
  EXPECT_NE(error_of([&] { run_training(o); }).find("does not exist"), std::string::npos);
}

TEST(Trainer, ResumeGivesTheLossesOfAnUninterruptedRun) {
  const std::string config = write_config("resume");
  TrainOptions straight;
  straight.config_path = config, straight.out_dir = workspace().root + "/straight", straight.quiet = true;
  const TrainResult a = run_training(straight);
  EXPECT_EQ(a.last_step, 6);
  for (const char* f : {"config.json", "metrics.jsonl", "loss.png", "checkpoints/step_00000003.h5", "checkpoints/step_00000006.h5"})
    EXPECT_TRUE(fs::exists(straight.out_dir + "/" + f)) << f;

  TrainOptions interrupted = straight;
  interrupted.out_dir = workspace().root + "/interrupted";
  interrupted.stop_after = 4;  // one step past the checkpoint at 3: its log line must be dropped on resume
  run_training(interrupted);
  TrainOptions resumed = interrupted;
  resumed.stop_after = -1;
  resumed.resume = true;
  const TrainResult b = run_training(resumed);
  EXPECT_EQ(b.first_step, 3);
  EXPECT_EQ(b.last_step, 6);
  const std::vector<double> la = losses(straight.out_dir), lb = losses(interrupted.out_dir);
  ASSERT_EQ(la.size(), 6u);
  EXPECT_EQ(la, lb);  // exactly
  EXPECT_LT(la.back(), la.front());
  // Resuming a run with no checkpoint is refused.
  TrainOptions fresh = straight;
  fresh.out_dir = workspace().root + "/fresh", fresh.resume = true;
  EXPECT_NE(error_of([&] { run_training(fresh); }).find("no checkpoint"), std::string::npos);
  // Resuming a finished run does nothing and says it is complete; its log is untouched.
  TrainOptions again = straight;
  again.resume = true;
  const TrainResult c = run_training(again);
  EXPECT_TRUE(c.already_complete);
  EXPECT_EQ(c.last_step, 6);
  EXPECT_EQ(losses(straight.out_dir), la);
  // A fresh run into a folder with checkpoints is refused (nothing is deleted).
  EXPECT_NE(error_of([&] { run_training(straight); }).find("already holds checkpoints"), std::string::npos);
}

TEST(Trainer, ANanLossStopsNamingTheStepAndClipAndKeepsTheLastCheckpoint) {
  const std::string config = write_config("nan");
  TrainOptions o;
  o.config_path = config, o.out_dir = workspace().root + "/nan", o.quiet = true;
  o.nan_weight_at_step = 4;  // after the checkpoint at step 3
  const std::string e = error_of([&] { run_training(o); });
  EXPECT_NE(e.find("nan at step 4 (clip: scene synth-"), std::string::npos) << e;
  EXPECT_NE(e.find(", frames "), std::string::npos) << e;
  const std::string last = o.out_dir + "/checkpoints/step_00000003.h5";
  EXPECT_NE(e.find("The last good checkpoint is " + last), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(o.out_dir + "/checkpoints/step_00000006.h5"));
  // The checkpoint is intact: it loads, and its weights are finite.
  Rng rng(0);
  const RunConfig rc = run_config(load_config(config));
  Detector<float> model(rc.backbone(), rc.header(), rng);
  CheckpointMeta meta;
  load_checkpoint(last, model, static_cast<Optimizer<float>*>(nullptr), &meta, true);
  EXPECT_EQ(meta.step, 3);
  for (auto& [name, p] : model.named_parameters())
    for (int64_t i = 0; i < p->numel(); ++i) ASSERT_TRUE(std::isfinite(p->value().data()[i])) << name;
  // The log has the steps before the NaN.
  EXPECT_EQ(losses(o.out_dir).size(), 3u);
}
