// Evaluating a trained detector; see detector_eval.h.
#include "train/detector_eval.h"

#include <chrono>
#include <cmath>
#include <filesystem>

#include "autograd/atomic_file.h"
#include "autograd/error.h"
#include "autograd/progress.h"
#include "autograd/tape.h"
#include "data/splits.h"
#include "layers/checkpoint.h"
#include "train/detection_metrics.h"
#include "train/nusc_eval.h"

namespace pnp {

namespace {

// The checkpoint records the config it was trained with: the grid and model must be the same.
void check_trained_config(const CheckpointMeta& meta, const Json& config, const DetectorEvalOptions& options) {
  if (meta.config_json.empty() || meta.config_json == "{}") return;
  const Json trained = Json::parse(meta.config_json);
  for (const char* key : {"voxels", "model"})
    PNP_CHECK(!trained.contains(key) || trained[key] == config[key], options.checkpoint, " was trained with another '", key,
              "' section than ", options.config_path, ": evaluate it with the config it was trained with (RUN_DIR/config.json)");
  PNP_CHECK(!trained.contains("data") || trained["data"]["sweeps"] == config["data"]["sweeps"], options.checkpoint,
            " was trained with data.sweeps = ", trained["data"]["sweeps"].dump(), ", the config says ", config["data"]["sweeps"].dump());
}

// A detection in the submission format (Note [Honest results files]): no velocity estimate, so the
// velocity prior and no attribute.
ResultBox result_box(const Detection& d, const RigidTransform& ego_to_global, const std::string& name, const ResultsConfig& priors) {
  const double height = priors.box_height_m.at(name);
  const Eigen::Vector3d g = ego_to_global.apply(Eigen::Vector3d(d.box.x, d.box.y, height / 2));
  const double yaw = d.box.yaw + ego_to_global.yaw();
  ResultBox r;
  r.translation = {g.x(), g.y(), g.z()};
  r.size = {d.box.width, d.box.length, height};
  r.rotation = {std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)};
  r.velocity = priors.velocity_prior_mps;
  r.detection_name = name;
  r.detection_score = d.score;
  r.attribute_name = "";
  return r;
}

}  // namespace

Json evaluate_detector(const DetectorEvalOptions& options) {
  const Json config = load_config(options.config_path);
  const RunConfig rc = run_config(config, options.config_path);
  const std::string split = options.split.empty() ? rc.data.val_split : options.split;
  Rng rng(0);
  Detector<float> model(rc.backbone(), rc.header(), rng);
  CheckpointMeta meta;
  load_checkpoint<float>(options.checkpoint, model, nullptr, &meta, true);
  check_trained_config(meta, config, options);
  model.eval();

  const NuScenes ns(rc.data.dataroot, rc.data.version);
  const std::vector<Row> scenes = split_scenes(ns, split);
  const DatasetIndex index(ns, scenes, rc.frames());
  LoaderConfig loader_config = rc.loader();
  loader_config.cache_path = "";
  const FrameLoader loader(ns, index, loader_config);
  const DetectionGrid grid = rc.detection_grid();
  const size_t classes = rc.model.classes.size();

  DetectionResults results;
  results.meta = {{"use_camera", false}, {"use_lidar", true}, {"use_radar", false}, {"use_map", false}, {"use_external", false}};
  std::vector<std::vector<ScoredBox>> sys_pred(classes), sys_gt(classes);  // per class
  int64_t frame_id = 0;
  ProgressBar progress("pnp_eval", index.frame_count(), "frames", options.quiet);
  const auto t0 = std::chrono::steady_clock::now();
  for (int32_t s = 0; s < int32_t(index.scenes.size()); ++s) {
    for (int32_t f = 0; f < int32_t(index.scenes[size_t(s)].frames.size()); ++f, ++frame_id) {
      const ClipFrame frame = loader.load(s, f, Augmentation{});
      std::vector<Detection> detections;
      {
        NoGradGuard no_grad;
        detections = decode_detections(model.forward(frame.voxels).value(), grid, rc.decode);
      }
      for (const Detection& d : detections) sys_pred[size_t(d.class_index)].push_back({frame_id, d.box, d.score});
      for (const BoxLabel& b : frame.labels)
        if (b.class_index >= 0 && b.in_range)
          sys_gt[size_t(b.class_index)].push_back({frame_id, BevBox{b.x, b.y, b.width, b.length, b.yaw}, 0});
      if (frame.frame.is_keyframe) {
        const std::string token = ns.token("sample", frame.frame.sample);
        results.sample_order.push_back(token);
        std::vector<ResultBox>& boxes = results.boxes[token];
        for (const Detection& d : detections)
          boxes.push_back(result_box(d, frame.ego_to_global, rc.model.classes[size_t(d.class_index)], rc.results));
      }
      progress.tick();
    }
  }
  progress.finish();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::filesystem::create_directories(options.out_dir);
  write_detection_results(options.out_dir + "/results_nusc_det.json", results);

  DetectionEvalConfig eval;
  eval.classes = rc.model.classes;
  const VoxelGridConfig& g = loader_config.voxels;
  eval.bev_range_m = std::min({std::abs(g.x_min), g.x_max, std::abs(g.y_min), g.y_max});
  Json metrics = evaluate_detection_results(ns, split, scenes, results, eval);
  // The system metrics over every 10 Hz frame replace the keyframe-only ones.
  int64_t n_gt = 0, n_pred = 0;
  for (size_t c = 0; c < classes; ++c) {
    metrics["system"][rc.model.classes[c]] = system_metrics(sys_pred[c], sys_gt[c], eval.iou_thresholds);
    n_gt += int64_t(sys_gt[c].size()), n_pred += int64_t(sys_pred[c].size());
  }
  metrics["counts"]["frames_system"] = "every 10 Hz frame";
  metrics["counts"]["frames"] = frame_id;
  metrics["counts"]["system_gt"] = n_gt;
  metrics["counts"]["system_predictions"] = n_pred;
  metrics["checkpoint"] = {{"path", options.checkpoint}, {"step", meta.step}};
  metrics["inference"] = {{"frames", frame_id}, {"seconds", seconds}, {"frames_per_s", double(frame_id) / seconds}};
  write_file_atomic(options.out_dir + "/metrics.json", metrics.dump(2) + "\n");
  return metrics;
}

}  // namespace pnp
