// The detection trainer; see trainer.h.
#include "train/trainer.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "autograd/error.h"
#include "autograd/progress.h"
#include "autograd/ops/elementwise.h"
#include "data/splits.h"
#include "data/synth/dataset_writer.h"
#include "layers/checkpoint.h"
#include "layers/optim.h"
#include "train/plot.h"

namespace pnp {

namespace {

namespace fs = std::filesystem;

std::string checkpoint_name(int64_t step) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "step_%08lld.h5", (long long)step);
  return buf;
}

// The newest checkpoint of a run folder, "" when there is none.
std::string newest_checkpoint(const fs::path& dir) {
  std::string best;
  if (!fs::is_directory(dir)) return best;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("step_", 0) == 0 && e.path().extension() == ".h5" && name > fs::path(best).filename().string()) best = e.path().string();
  }
  return best;
}

void write_text_atomic(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp);
    out << text;
    out.close();
    PNP_CHECK(out, "cannot write ", tmp.string());
  }
  fs::rename(tmp, path);
}

void plot_run(const fs::path& metrics, const fs::path& png) {
  std::ifstream in(metrics);
  PlotSeries total{"total", {20, 20, 20}, {}}, cls{"classification", {40, 110, 220}, {}}, reg{"regression", {220, 90, 40}, {}};
  for (std::string line; std::getline(in, line);) {
    if (line.empty()) continue;
    const Json j = Json::parse(line);
    const double s = j["step"].get<double>();
    total.points.push_back({s, j["loss"].get<double>()});
    cls.points.push_back({s, j["classification"].get<double>()});
    reg.points.push_back({s, j["regression"].get<double>()});
  }
  if (!total.points.empty()) plot_lines(png.string(), "detection training loss", "step", {total, cls, reg});
}

}  // namespace

TrainResult run_training(const TrainOptions& options) {
  const auto t_start = std::chrono::steady_clock::now();
  const Json config = load_config(options.config_path);
  DetectionRunConfig rc = detection_run_config(config);
  if (options.steps_override > 0) rc.steps = options.steps_override;
  TrainResult result;
  result.run_dir = options.out_dir.empty() ? "runs/" + fs::path(options.config_path).stem().string() : options.out_dir;
  const fs::path run(result.run_dir), checkpoints = run / "checkpoints";
  fs::create_directories(checkpoints);

  // The dataset; a synthetic one is generated when the dataroot does not exist yet.
  if (!fs::exists(fs::path(rc.dataroot) / rc.version)) {
    PNP_CHECK(rc.synth_scenes > 0, "data.dataroot ", rc.dataroot, "/", rc.version, " does not exist (set data.dataroot to a nuScenes dataset, "
              "or data.synth_scenes > 0 to generate a synthetic one there)");
    std::fprintf(stderr, "pnp_train: %s/%s is empty: generating %lld synthetic scenes with pnp_synth (seed %llu)\n", rc.dataroot.c_str(),
                 rc.version.c_str(), (long long)rc.synth_scenes, (unsigned long long)rc.synth_seed);
    synth::SynthOptions so;
    so.out = rc.dataroot, so.version = rc.version, so.scenes = int(rc.synth_scenes), so.seed = rc.synth_seed, so.quiet = options.quiet;
    so.return_boxes = false;
    synth::write_synthetic_dataset(so);
  }
  const NuScenes ns(rc.dataroot, rc.version);
  const DatasetIndex index(ns, split_scenes(ns, rc.train_split), rc.frames);
  const FrameLoader loader(ns, index, rc.loader);
  const ClipSampler sampler(index, int32_t(rc.clip_length), rc.seed, rc.augment);
  const DetectionGrid grid = DetectionGrid::from_voxels(rc.loader.voxels);

  Rng init_rng(rc.seed);
  Detector<float> model(rc.backbone, rc.header, init_rng);
  Adam<float> adam(model.named_parameters(), AdamOptions(rc.lr));
  StepDecaySchedule schedule;
  schedule.base_lr = rc.lr, schedule.total_steps = rc.steps, schedule.milestones = rc.lr_milestones, schedule.gamma = rc.lr_decay;
  schedule.warmup_steps = rc.warmup_steps;
  std::vector<Var<float>*> params = model.parameters();

  int64_t step = 0;
  const fs::path metrics_path = run / "metrics.jsonl";
  if (options.resume) {
    const std::string latest = newest_checkpoint(checkpoints);
    PNP_CHECK(!latest.empty(), "--resume: no checkpoint in ", checkpoints.string(), " (start without --resume)");
    CheckpointMeta meta;
    load_checkpoint(latest, model, &adam, &meta, true);
    step = meta.step;
    result.last_checkpoint = latest;
    // Keep the log lines up to the checkpoint, so the continued log reads as one run.
    std::string kept;
    std::ifstream in(metrics_path);
    for (std::string line; std::getline(in, line);)
      if (!line.empty() && Json::parse(line)["step"].get<int64_t>() <= step) kept += line + "\n";
    write_text_atomic(metrics_path, kept);
    std::fprintf(stderr, "pnp_train: resumed from %s at step %lld\n", latest.c_str(), (long long)step);
  } else {
    PNP_CHECK(newest_checkpoint(checkpoints).empty(), run.string(), " already holds checkpoints of another run: continue it with --resume, "
              "or give another --out (nothing is deleted)");
    write_text_atomic(metrics_path, "");
  }
  write_text_atomic(run / "config.json", config.dump(2) + "\n");
  result.first_step = step;

  std::ofstream metrics(metrics_path, std::ios::app);
  const int64_t end = options.stop_after >= 0 ? std::min(rc.steps, options.stop_after) : rc.steps;
  ProgressBar progress("pnp_train", rc.steps, "steps", options.quiet);
  progress.tick(step);
  auto save = [&](int64_t at) {
    CheckpointMeta meta;
    meta.step = at;
    meta.config_json = config.dump();
    const std::string path = (checkpoints / checkpoint_name(at)).string();
    save_checkpoint(path, model, &adam, meta);
    result.last_checkpoint = path;
    plot_run(metrics_path, run / "loss.png");
  };

  double window_loss = 0, window_cls = 0, window_reg = 0, window_pos = 0, window_grad = 0, window_position = 0, window_size = 0,
         window_heading = 0;
  int64_t window = 0;
  auto window_start = std::chrono::steady_clock::now();
  const int64_t first_step = step;  // by value: the worker must not see `step` move
  BackgroundLoader background(loader, [&sampler, first_step](int64_t i) { return sampler.spec(first_step + i); }, end - step, 3);
  while (step < end) {
    std::optional<Clip> clip = background.next();
    PNP_CHECK(clip.has_value(), "pnp_train: the loader ended early at step ", step);
    adam.set_lr(schedule.lr(step));
    adam.zero_grad();
    Var<float> total, cls, reg;
    int64_t positives = 0;
    double position = 0, size = 0, heading = 0;
    for (const ClipFrame& frame : clip->frames) {
      const DetectionTargets targets = make_detection_targets(frame.labels, grid, int64_t(rc.classes.size()), rc.targets);
      const DetectionLoss loss = detection_loss(model.forward(frame.voxels), targets, rc.loss);
      total = total.defined() ? total + loss.total : loss.total;
      cls = cls.defined() ? cls + loss.classification : loss.classification;
      reg = reg.defined() ? reg + loss.regression : loss.regression;
      positives += loss.positives;
      position += loss.position, size += loss.size, heading += loss.heading;
    }
    const double frames = double(clip->frames.size());
    total = total / frames;
    const double loss_value = total.value().data()[0];
    if (!std::isfinite(loss_value)) {
      const SceneFrames& s = index.scenes[size_t(clip->spec.scene)];
      throw Error(detail::concat("the loss is ", loss_value, " at step ", step, " (clip: scene ", s.name, ", frames ", clip->spec.start, "..",
                                 clip->spec.start + clip->spec.length - 1, "); stopping. The last good checkpoint is ",
                                 result.last_checkpoint.empty() ? std::string("(none yet)") : result.last_checkpoint,
                                 ". Lower train.lr or raise train.warmup_steps, or check that scene's data."));
    }
    total.backward();
    const double grad_norm = clip_grad_norm(params, rc.grad_clip);
    PNP_CHECK(std::isfinite(grad_norm), "the gradient norm is ", grad_norm, " at step ", step, " (loss ", loss_value,
              "); stopping before the weights are touched. The last good checkpoint is ",
              result.last_checkpoint.empty() ? std::string("(none yet)") : result.last_checkpoint, ". Lower train.lr or raise train.warmup_steps.");
    adam.step();
    ++step;
    window_loss += loss_value, window_cls += cls.value().data()[0] / frames, window_reg += reg.value().data()[0] / frames;
    window_pos += double(positives) / frames, window_grad += grad_norm;
    window_position += position / frames, window_size += size / frames, window_heading += heading / frames;
    ++window;
    char status[160];
    std::snprintf(status, sizeof status, "loss %.4f (cls %.4f, reg %.4f)", loss_value, cls.value().data()[0] / frames, reg.value().data()[0] / frames);
    progress.tick(1, status);
    if (step % rc.log_every == 0 || step == end) {
      const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - window_start).count();
      Json line{{"step", step},
                {"loss", window_loss / double(window)},
                {"classification", window_cls / double(window)},
                {"regression", window_reg / double(window)},
                {"regression_position", window_position / double(window)},
                {"regression_size", window_size / double(window)},
                {"regression_heading", window_heading / double(window)},
                {"positives", window_pos / double(window)},
                {"grad_norm", window_grad / double(window)},
                {"lr", schedule.lr(step - 1)},
                {"steps_per_s", double(window) / dt},
                {"loader_wait_s", background.wait_seconds()}};
      metrics << line.dump() << "\n";
      metrics.flush();
      window_loss = window_cls = window_reg = window_pos = window_grad = window_position = window_size = window_heading = 0;
      window = 0;
      window_start = std::chrono::steady_clock::now();
    }
    result.final_loss = loss_value;
    if (step % rc.checkpoint_every == 0 || step == rc.steps) save(step);
  }
  progress.finish();
  metrics.close();
  plot_run(metrics_path, run / "loss.png");
  result.last_step = step;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return result;
}

}  // namespace pnp
