// pnp_train's trainer: a run writes its folder; a run interrupted and resumed from its checkpoint
// logs exactly the losses of an uninterrupted run; resuming a finished run says so; a diverged
// run (NaN) stops naming the step and the clip and keeps its last good checkpoint; two runs from one
// seed are bit-identical; the w/o-track baseline trains through the same loop. Trains tiny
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
#include "pnpnet/wo_track.h"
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
    "model": {"kind": "detector", "backbone": {"stem_channels": [8, 8], "scale_channels": [16, 16, 16], "cross_scale_modules": 1, "output_channels": 16,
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

TEST(Trainer, ASyntheticWorldOfAnotherSizeIsRefusedByName) {
  // The workspace's world has 2 scenes (1 train, 1 val); a config asking for 3 must not train on it silently.
  const std::string bigger = write_config("bigger_world", [](Json& c) { c["data"]["synth_scenes"] = 3; });
  TrainOptions o;
  o.config_path = bigger, o.out_dir = workspace().root + "/run_bigger", o.quiet = true;
  const std::string error = error_of([&] { run_training(o); });
  EXPECT_NE(error.find("splits.json has 1 + 1 train + val scenes"), std::string::npos) << error;
  EXPECT_NE(error.find("data.synth_scenes = 3"), std::string::npos) << error;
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
  interrupted.build = {{"commit", "first"}};
  run_training(interrupted);
  TrainOptions resumed = interrupted;
  resumed.stop_after = -1;
  resumed.resume = true;
  resumed.build = {{"commit", "second"}};
  const TrainResult b = run_training(resumed);
  EXPECT_EQ(b.first_step, 3);
  EXPECT_EQ(b.last_step, 6);
  // Each start names its build (Note [Records name their code]); a run without one writes none.
  std::ifstream build_file(interrupted.out_dir + "/build.json");
  const Json builds = Json::parse(build_file);
  ASSERT_EQ(builds["starts"].size(), 2u);
  EXPECT_EQ(builds["starts"][0]["first_step"], 0);
  EXPECT_EQ(builds["starts"][0]["build"]["commit"], "first");
  EXPECT_EQ(builds["starts"][1]["first_step"], 3);
  EXPECT_EQ(builds["starts"][1]["build"]["commit"], "second");
  EXPECT_FALSE(fs::exists(straight.out_dir + "/build.json"));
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

// PnPNet through the same loop: detector steps first, then clips through the whole online loop
// (memory frames, a batch of two clips, only the last frame's backbone pass on the tape); a resume
// across the phase boundary logs the losses of an uninterrupted run, bit for bit.
TEST(Trainer, PnPNetTrainsAfterItsDetectorAndResumesExactly) {
  const std::string config = write_config("pnpnet", [](Json& c) {
    c["model"]["kind"] = "pnpnet";
    c["tracking"] = Json::parse(R"({"track_length": 3, "feature_memory": 3, "heads": {"object_feature": 8, "merge_hidden": [8],
        "trajectory_feature": 8, "pair_hidden": [8], "unary_hidden": [8], "refine_hidden": [8], "predict_hidden": [8], "refine_waypoints": 2}})");
    c["train"]["detector_steps"] = 2, c["train"]["steps"] = 4, c["train"]["clip_length"] = 4, c["train"]["memory_frames"] = 1;
    c["train"]["batch_clips"] = 2, c["train"]["tape_frames"] = 1, c["train"]["checkpoint_every"] = 3;
  });
  TrainOptions straight;
  straight.config_path = config, straight.out_dir = workspace().root + "/pnp_straight", straight.quiet = true;
  EXPECT_EQ(run_training(straight).last_step, 6);
  std::ifstream in(straight.out_dir + "/metrics.jsonl");
  std::vector<Json> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(Json::parse(line));
  ASSERT_EQ(lines.size(), 6u);
  EXPECT_FALSE(lines[1].contains("affinity"));  // the detector's steps
  for (const char* term : {"detect", "affinity", "sot", "refine_score", "refine_reg", "predict", "tracks"})
    EXPECT_TRUE(lines[5].contains(term)) << term;
  TrainOptions interrupted = straight;
  interrupted.out_dir = workspace().root + "/pnp_interrupted", interrupted.stop_after = 4;
  run_training(interrupted);
  interrupted.stop_after = -1, interrupted.resume = true;
  EXPECT_EQ(run_training(interrupted).first_step, 3);
  EXPECT_EQ(losses(straight.out_dir), losses(interrupted.out_dir));  // exactly
  // The whole model is in the checkpoint: it loads strictly into PnPNet.
  const Json c = load_config(config);
  const RunConfig rc = run_config(c, config);
  Rng rng(0);
  PnPNet<float> model(rc.backbone(), rc.header(), rc.tracker_config(), rng);
  EXPECT_NO_THROW(load_checkpoint<float>(straight.out_dir + "/checkpoints/step_00000006.h5", model, nullptr, nullptr, true));
}

// train.detector_lr_scale 0: the tracker phase leaves the backbone and header at the detector
// phase's weights, bit for bit, where the default rate moves them; the detector phase is the same.
TEST(Trainer, TheDetectorRateScaleHoldsTheDetectorInTheTrackerPhase) {
  const auto run = [](const std::string& name, double scale) {
    const std::string config = write_config(name, [scale](Json& c) {
      c["model"]["kind"] = "pnpnet";
      c["tracking"] = Json::parse(R"({"track_length": 3, "feature_memory": 3, "heads": {"object_feature": 8, "merge_hidden": [8],
          "trajectory_feature": 8, "pair_hidden": [8], "unary_hidden": [8], "refine_hidden": [8], "predict_hidden": [8], "refine_waypoints": 2}})");
      c["train"]["detector_steps"] = 2, c["train"]["steps"] = 2, c["train"]["clip_length"] = 4, c["train"]["memory_frames"] = 1;
      c["train"]["checkpoint_every"] = 2, c["train"]["detector_lr_scale"] = scale;
    });
    TrainOptions o;
    o.config_path = config, o.out_dir = workspace().root + "/" + name, o.quiet = true;
    EXPECT_EQ(run_training(o).last_step, 4);
    // The backbone's and header's weights after the detector phase and at the end.
    const RunConfig rc = run_config(load_config(config), config);
    std::vector<std::vector<Tensor<float>>> weights;
    for (const char* step : {"step_00000002.h5", "step_00000004.h5"}) {
      Rng rng(0);
      PnPNet<float> model(rc.backbone(), rc.header(), rc.tracker_config(), rng);
      load_checkpoint<float>(o.out_dir + "/checkpoints/" + step, model, nullptr, nullptr, true);
      weights.emplace_back();
      for (const auto& [pname, p] : model.named_parameters())
        if (pname.rfind("backbone.", 0) == 0 || pname.rfind("header.", 0) == 0) weights.back().push_back(p->value().clone());
    }
    return weights;
  };
  auto same = [](const Tensor<float>& a, const Tensor<float>& b) { return (a.array() == b.array()).all(); };
  const auto held = run("pnp_scale0", 0.0), trained = run("pnp_scale1", 1.0);
  ASSERT_FALSE(held[0].empty());
  size_t moved = 0;
  for (size_t i = 0; i < held[0].size(); ++i) {
    EXPECT_TRUE(same(held[0][i], trained[0][i])) << "the detector phase trains at the full rate either way";
    EXPECT_TRUE(same(held[0][i], held[1][i])) << "tensor " << i << " of the backbone and header moved at scale 0";
    moved += !same(trained[0][i], trained[1][i]);
  }
  EXPECT_GT(moved, held[0].size() / 2) << "at scale 1 the tracker phase trains the detector too";
  const std::string detector_config = write_config("detector_scale", [](Json& c) { c["train"]["detector_lr_scale"] = 0.5; });
  TrainOptions d;
  d.config_path = detector_config, d.out_dir = workspace().root + "/detector_scale", d.quiet = true;
  EXPECT_NE(error_of([&] { run_training(d); }).find("'train.detector_lr_scale'"), std::string::npos);
}

// Two runs from one seed log the same values (every term but the timings) and end on the same
// weights, bit for bit; the w/o-track baseline trains through the same loop, its detector phase
// the same as PnPNet's.
TEST(Trainer, TwoRunsWithOneSeedAreBitIdenticalAndTheWoTrackBaselineSharesTheDetectorPhase) {
  auto config_of = [](const std::string& name, const std::string& kind) {
    return write_config(name, [&](Json& c) {
      c["model"]["kind"] = kind;
      c["model"]["forecast_header"] = Json::parse(R"({"layers": 1, "channels": 8, "norm_groups": 4})");
      c["tracking"] = Json::parse(R"({"track_length": 3, "feature_memory": 3, "heads": {"object_feature": 8, "merge_hidden": [8],
          "trajectory_feature": 8, "pair_hidden": [8], "unary_hidden": [8], "refine_hidden": [8], "predict_hidden": [8], "refine_waypoints": 2}})");
      c["train"]["detector_steps"] = 2, c["train"]["steps"] = 3, c["train"]["clip_length"] = 4, c["train"]["memory_frames"] = 1;
    });
  };
  auto run = [](const std::string& config, const std::string& out) {
    TrainOptions o;
    o.config_path = config, o.out_dir = workspace().root + "/" + out, o.quiet = true;
    run_training(o);
    std::vector<Json> lines;
    std::ifstream in(o.out_dir + "/metrics.jsonl");
    for (std::string line; std::getline(in, line);) {
      Json j = Json::parse(line);
      j.erase("steps_per_s"), j.erase("loader_wait_s"), j.erase("exchange_s");  // timings
      lines.push_back(j);
    }
    return lines;
  };
  const std::string pnpnet = config_of("same_seed", "pnpnet");
  const std::vector<Json> first = run(pnpnet, "same_seed_a"), second = run(pnpnet, "same_seed_b");
  ASSERT_EQ(first.size(), 5u);
  EXPECT_EQ(first, second);
  const RunConfig rc = run_config(load_config(pnpnet), pnpnet);
  Rng rng_a(3), rng_b(4);
  PnPNet<float> a(rc.backbone(), rc.header(), rc.tracker_config(), rng_a), b(rc.backbone(), rc.header(), rc.tracker_config(), rng_b);
  load_checkpoint<float>(workspace().root + "/same_seed_a/checkpoints/step_00000005.h5", a, nullptr, nullptr, true);
  load_checkpoint<float>(workspace().root + "/same_seed_b/checkpoints/step_00000005.h5", b, nullptr, nullptr, true);
  const auto pa = a.named_parameters(), pb = b.named_parameters();
  for (size_t k = 0; k < pa.size(); ++k)
    for (int64_t i = 0; i < pa[k].second->value().numel(); ++i)
      ASSERT_EQ(pa[k].second->value().data()[i], pb[k].second->value().data()[i]) << pa[k].first;
  const std::vector<Json> wo_track = run(config_of("wo_track", "wo_track"), "wo_track");
  ASSERT_EQ(wo_track.size(), 5u);
  for (size_t k = 0; k < 2; ++k) EXPECT_EQ(wo_track[k], first[k]) << "detector step " << k + 1;
  for (size_t k = 2; k < 5; ++k) {
    EXPECT_TRUE(wo_track[k].contains("predict") && wo_track[k].contains("detect")) << k;
    EXPECT_FALSE(wo_track[k].contains("affinity")) << k;
  }
  // (This tiny world's cars near the ego are parked: its forecast loss is 0 here; train/test_forecast_targets.cpp checks the loss.)
  const std::string wo_config = workspace().root + "/wo_track.json";
  const RunConfig wc = run_config(load_config(wo_config), wo_config);
  Rng rng_c(5);
  WoTrackNet<float> baseline(wc.backbone(), wc.header(), wc.forecast_header(), wc.forecast_waypoints(), rng_c);
  EXPECT_NO_THROW(load_checkpoint<float>(workspace().root + "/wo_track/checkpoints/step_00000005.h5", baseline, nullptr, nullptr, true));
}

TEST(Trainer, PnPNetsBadInputIsNamedBeforeAnyWork) {
  auto error_for = [](const std::string& name, const std::function<void(Json&)>& edit) {
    const std::string config = write_config(name, [&](Json& c) {
      c["model"]["kind"] = "pnpnet";
      c["train"]["detector_steps"] = 1;
      edit(c);
    });
    TrainOptions o;
    o.config_path = config, o.out_dir = workspace().root + "/" + name, o.quiet = true;
    return error_of([&] { run_training(o); });
  };
  EXPECT_NE(error_for("t0", [](Json& c) { c["tracking"]["track_length"] = 2; }).find("'tracking.heads.refine_waypoints' (T0 = 4)"),
            std::string::npos);
  EXPECT_NE(error_for("memory", [](Json& c) { c["tracking"]["feature_memory"] = 8; }).find("'tracking.feature_memory'"), std::string::npos);
  EXPECT_NE(error_for("untrained", [](Json& c) { c["train"].erase("detector_steps"); }).find("give 'train.init_from'"), std::string::npos);
  EXPECT_NE(error_for("long", [](Json& c) { c["train"]["clip_length"] = 100000; })
                .find("'train.clip_length' (100000) is longer than every scene"),
            std::string::npos);
  // A detector of another grid and widths as init_from.
  const std::string other = write_config("other", [](Json& c) { c["model"]["backbone"]["output_channels"] = 8; });
  TrainOptions o;
  o.config_path = other, o.out_dir = workspace().root + "/other_run", o.quiet = true, o.steps_override = 1;
  run_training(o);
  const std::string init = workspace().root + "/other_run/checkpoints/step_00000001.h5";
  EXPECT_NE(error_for("init", [&](Json& c) { c["train"].erase("detector_steps"), c["train"]["init_from"] = init; })
                .find("is a model of other shapes"),
            std::string::npos);
  // Named before any data work: the same checkpoint with a dataset that does not exist.
  EXPECT_NE(error_for("init_first",
                      [&](Json& c) {
                        c["train"].erase("detector_steps"), c["train"]["init_from"] = init;
                        c["data"]["dataroot"] = "/nonexistent/data";
                      })
                .find("is a model of other shapes"),
            std::string::npos);
  EXPECT_NE(
      error_for("init_modules",
                [&](Json& c) {
                  c["train"].erase("detector_steps"), c["train"]["init_from"] = init, c["train"]["init_modules"] = {"backbone", "heads"};
                })
          .find("'train.init_modules' names 'heads'"),
      std::string::npos);
  EXPECT_NE(error_for("init_missing", [](Json& c) { c["train"].erase("detector_steps"), c["train"]["init_from"] = "/nonexistent.h5"; })
                .find("does not exist"),
            std::string::npos);  // A detector of the same widths on another voxel grid: every shape fits, the grid does not.
  const std::string finer = write_config("finer", [](Json& c) { c["voxels"]["size"] = Json::parse("[0.25, 0.25, 1.0]"); });
  TrainOptions f;
  f.config_path = finer, f.out_dir = workspace().root + "/finer_run", f.quiet = true, f.steps_override = 1;
  run_training(f);
  const std::string finer_init = workspace().root + "/finer_run/checkpoints/step_00000001.h5";
  EXPECT_NE(error_for("init_grid", [&](Json& c) { c["train"].erase("detector_steps"), c["train"]["init_from"] = finer_init; })
                .find("was trained on another voxel grid"),
            std::string::npos);
}
