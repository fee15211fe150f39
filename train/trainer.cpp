// The detection trainer; see trainer.h.
#include "train/trainer.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>

#include "autograd/atomic_file.h"
#include "autograd/error.h"
#include "autograd/ops/elementwise.h"
#include "autograd/progress.h"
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

// Generates the synthetic dataset when the config asks for one and the dataroot is missing.
void ensure_dataset(const RunConfig& rc, bool quiet) {
  if (fs::exists(fs::path(rc.data.dataroot) / rc.data.version)) return;
  PNP_CHECK(rc.data.synth_scenes > 0, "data.dataroot ", rc.data.dataroot, "/", rc.data.version,
            " does not exist (set data.dataroot to a nuScenes dataset, or data.synth_scenes > 0 to generate a synthetic one there)");
  std::fprintf(stderr, "pnp_train: %s/%s is empty: generating %lld synthetic scenes with pnp_synth (seed %llu)\n", rc.data.dataroot.c_str(),
               rc.data.version.c_str(), (long long)rc.data.synth_scenes, (unsigned long long)rc.data.synth_seed);
  synth::SynthOptions so;
  so.out = rc.data.dataroot, so.version = rc.data.version, so.scenes = int(rc.data.synth_scenes), so.seed = rc.data.synth_seed;
  so.quiet = quiet, so.return_boxes = false;
  synth::write_synthetic_dataset(so);
}

// Named values summed over steps (or frames), in first-seen order.
class NamedSums {
 public:
  void add(const std::string& name, double value) {
    for (auto& [n, sum] : sums_)
      if (n == name) {
        sum += value;
        return;
      }
    sums_.emplace_back(name, value);
  }
  void end_step() { ++steps_; }
  int64_t steps() const { return steps_; }
  std::vector<std::pair<std::string, double>> means() const {
    std::vector<std::pair<std::string, double>> out;
    for (const auto& [name, sum] : sums_) out.emplace_back(name, sum / double(steps_));
    return out;
  }
  void reset() { sums_.clear(), steps_ = 0; }

 private:
  std::vector<std::pair<std::string, double>> sums_;
  int64_t steps_ = 0;
};

// One clip through the detector: the loss (the mean over its frames) and its terms for the log.
struct ClipLoss {
  Var<float> total;                                   // scalar, on the tape
  std::vector<std::pair<std::string, double>> terms;  // "loss", then DetectionLoss::log_terms, per-frame means
  double term(const std::string& name) const {
    for (const auto& [n, v] : terms)
      if (n == name) return v;
    throw Error("ClipLoss: no term '" + name + "'");
  }
};

ClipLoss clip_loss(Detector<float>& model, const Clip& clip, const RunConfig& rc, const DetectionGrid& grid) {
  Var<float> total;
  NamedSums frames;
  for (const ClipFrame& frame : clip.frames) {
    const DetectionTargets targets = make_detection_targets(frame.labels, grid, int64_t(rc.model.classes.size()), rc.targets);
    const DetectionLoss<float> loss = detection_loss(model.forward(frame.voxels), targets, rc.loss);
    total = total.defined() ? total + loss.total : loss.total;
    for (const auto& [name, value] : loss.log_terms()) frames.add(name, value);
    frames.end_step();
  }
  ClipLoss out;
  out.total = total / double(clip.frames.size());
  out.terms = {{"loss", double(out.total.item())}};
  for (const auto& term : frames.means()) out.terms.push_back(term);
  return out;
}

std::string describe_clip(const DatasetIndex& index, const ClipSpec& spec) {
  return detail::concat("scene ", index.scenes[size_t(spec.scene)].name, ", frames ", spec.start, "..", spec.start + spec.length - 1);
}

std::string last_good(const std::string& checkpoint) { return checkpoint.empty() ? std::string("(none yet)") : checkpoint; }

// Restores model, optimizer and step from the newest checkpoint and trims the log to it.
int64_t resume_run(const fs::path& checkpoints, const fs::path& metrics_path, Detector<float>& model, Adam<float>& adam,
                   TrainResult& result) {
  const std::string latest = newest_checkpoint(checkpoints);
  PNP_CHECK(!latest.empty(), "--resume: no checkpoint in ", checkpoints.string(), " (start without --resume)");
  CheckpointMeta meta;
  load_checkpoint(latest, model, &adam, &meta, true);
  result.last_checkpoint = latest;
  // Keep the log lines up to the checkpoint, so the continued log reads as one run.
  std::string kept;
  std::ifstream in(metrics_path);
  for (std::string line; std::getline(in, line);)
    if (!line.empty() && Json::parse(line)["step"].get<int64_t>() <= meta.step) kept += line + "\n";
  write_file_atomic(metrics_path.string(), kept);
  return meta.step;
}

// Resumes from the newest checkpoint, or starts afresh in an empty run folder; the step to start at.
int64_t start_or_resume(const TrainOptions& options, const fs::path& run, Detector<float>& model, Adam<float>& adam, TrainResult& result) {
  const fs::path checkpoints = run / "checkpoints", metrics_path = run / "metrics.jsonl";
  if (options.resume) {
    const int64_t step = resume_run(checkpoints, metrics_path, model, adam, result);
    std::fprintf(stderr, "pnp_train: resumed from %s at step %lld\n", result.last_checkpoint.c_str(), (long long)step);
    return step;
  }
  PNP_CHECK(newest_checkpoint(checkpoints).empty(), run.string(),
            " already holds checkpoints of another run: continue it with --resume, or give another --out (nothing is deleted)");
  write_file_atomic(metrics_path.string(), "");
  return 0;
}

// One optimizer step on one clip: forward, the NaN checks (naming the step, counted from 1, and
// the clip), backward, clipping, Adam. Returns the clip's loss terms and sets grad_norm.
ClipLoss train_step(Detector<float>& model, Adam<float>& adam, const Clip& clip, const RunConfig& rc, const DetectionGrid& grid,
                    const DatasetIndex& index, int64_t step, const std::string& last_checkpoint, double& grad_norm) {
  const ClipLoss loss = clip_loss(model, clip, rc, grid);
  const double loss_value = loss.term("loss");
  PNP_CHECK(std::isfinite(loss_value), "the loss is ", loss_value, " at step ", step + 1, " (clip: ", describe_clip(index, clip.spec),
            "); stopping. The last good checkpoint is ", last_good(last_checkpoint),
            ". Lower train.lr or raise train.warmup_steps, or check that scene's data.");
  loss.total.backward();
  grad_norm = clip_grad_norm(model.parameters(), rc.train.grad_clip);
  PNP_CHECK(std::isfinite(grad_norm), "the gradient norm is ", grad_norm, " at step ", step + 1,
            " (clip: ", describe_clip(index, clip.spec), ", loss ", loss_value,
            "); stopping before the weights are touched. The last good checkpoint is ", last_good(last_checkpoint),
            ". Lower train.lr or raise train.warmup_steps.");
  adam.step();
  return loss;
}

}  // namespace

TrainResult run_training(const TrainOptions& options) {
  const auto t_start = std::chrono::steady_clock::now();
  const Json config = load_config(options.config_path);
  RunConfig rc = run_config(config, options.config_path);
  if (options.steps_override > 0) rc.train.steps = options.steps_override;
  const TrainConfig& tc = rc.train;
  TrainResult result;
  result.run_dir = options.out_dir.empty() ? "runs/" + fs::path(options.config_path).stem().string() : options.out_dir;
  const fs::path run(result.run_dir), checkpoints = run / "checkpoints", metrics_path = run / "metrics.jsonl";
  fs::create_directories(checkpoints);

  ensure_dataset(rc, options.quiet);
  const NuScenes ns(rc.data.dataroot, rc.data.version);
  const DatasetIndex index(ns, split_scenes(ns, rc.data.train_split), rc.frames());
  const FrameLoader loader(ns, index, rc.loader());
  const ClipSampler sampler(index, int32_t(tc.clip_length), tc.seed, tc.augment);
  const DetectionGrid grid = rc.detection_grid();
  Rng init_rng(tc.seed);
  Detector<float> model(rc.backbone(), rc.header(), init_rng);
  Adam<float> adam(model.named_parameters(), AdamOptions(tc.lr));
  StepDecaySchedule schedule;
  schedule.base_lr = tc.lr, schedule.total_steps = tc.steps, schedule.milestones = tc.lr_milestones, schedule.gamma = tc.lr_decay;
  schedule.warmup_steps = tc.warmup_steps;

  int64_t step = start_or_resume(options, run, model, adam, result);
  result.first_step = result.last_step = step;
  if (step >= tc.steps) {
    std::fprintf(stderr, "pnp_train: %s is already complete at step %lld (train.steps = %lld): nothing to do\n", result.run_dir.c_str(),
                 (long long)step, (long long)tc.steps);
    result.already_complete = true;
    return result;
  }
  write_file_atomic((run / "config.json").string(), config.dump(2) + "\n");
  std::ofstream metrics(metrics_path, std::ios::app);
  const int64_t end = options.stop_after >= 0 ? std::min(tc.steps, options.stop_after) : tc.steps;
  ProgressBar progress("pnp_train", tc.steps, "steps", options.quiet);
  progress.tick(step);
  NamedSums window;  // over the logging window
  auto window_start = std::chrono::steady_clock::now();
  const int64_t first_step = step;  // by value: the worker must not see `step` move
  BackgroundLoader background(
      loader, [&sampler, first_step](int64_t i) { return sampler.spec(first_step + i); }, end - step, 3);
  while (step < end) {
    std::optional<Clip> clip = background.next();
    PNP_CHECK(clip.has_value(), "pnp_train: the loader ended early at step ", step);
    adam.set_lr(schedule.lr(step));
    adam.zero_grad();
    if (step + 1 == options.nan_weight_at_step)
      model.parameters().back()->mutable_value().data()[0] = std::numeric_limits<float>::quiet_NaN();
    double grad_norm = 0;
    const ClipLoss loss = train_step(model, adam, *clip, rc, grid, index, step, result.last_checkpoint, grad_norm);
    ++step;
    for (const auto& [name, value] : loss.terms) window.add(name, value);
    window.add("grad_norm", grad_norm);
    window.end_step();
    char status[160];
    std::snprintf(status, sizeof status, "loss %.4f (cls %.4f, reg %.4f)", loss.term("loss"), loss.term("classification"),
                  loss.term("regression"));
    progress.tick(1, status);
    if (step % tc.log_every == 0 || step == end) {
      Json line{{"step", step}};
      for (const auto& [name, mean] : window.means()) line[name] = mean;
      line["lr"] = schedule.lr(step - 1);
      line["steps_per_s"] = double(window.steps()) / std::chrono::duration<double>(std::chrono::steady_clock::now() - window_start).count();
      line["loader_wait_s"] = background.wait_seconds();
      metrics << line.dump() << "\n" << std::flush;
      window.reset();
      window_start = std::chrono::steady_clock::now();
    }
    result.final_loss = loss.term("loss");
    if (step % tc.checkpoint_every == 0 || step == tc.steps) {
      const std::string path = (checkpoints / checkpoint_name(step)).string();
      save_checkpoint(path, model, &adam, CheckpointMeta{step, {}, config.dump()});
      result.last_checkpoint = path;
      plot_run(metrics_path, run / "loss.png");
    }
  }
  progress.finish();
  metrics.close();
  plot_run(metrics_path, run / "loss.png");
  result.last_step = step;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return result;
}

}  // namespace pnp
