// Evaluating a trained detector; see detector_eval.h.
#include "train/detector_eval.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "autograd/error.h"
#include "autograd/progress.h"
#include "autograd/tape.h"
#include "data/splits.h"
#include "layers/checkpoint.h"
#include "train/detection_metrics.h"
#include "train/nusc_eval.h"

namespace pnp {

Json evaluate_detector(const DetectorEvalOptions& options) {
  const Json config = load_config(options.config_path);
  const DetectionRunConfig rc = detection_run_config(config);
  const std::string split = options.split.empty() ? rc.val_split : options.split;
  Rng rng(0);
  Detector<float> model(rc.backbone, rc.header, rng);
  CheckpointMeta meta;
  load_checkpoint<float>(options.checkpoint, model, nullptr, &meta, true);
  // The checkpoint records the config it was trained with: the grid and model must be the same.
  if (!meta.config_json.empty() && meta.config_json != "{}") {
    const Json trained = Json::parse(meta.config_json);
    for (const char* key : {"voxels", "model"})
      PNP_CHECK(!trained.contains(key) || trained[key] == config[key], options.checkpoint, " was trained with another '", key, "' section than ",
                options.config_path, ": evaluate it with the config it was trained with (RUN_DIR/config.json)");
    PNP_CHECK(!trained.contains("data") || trained["data"]["sweeps"] == config["data"]["sweeps"], options.checkpoint,
              " was trained with data.sweeps = ", trained["data"]["sweeps"].dump(), ", the config says ", config["data"]["sweeps"].dump());
  }
  model.eval();

  const NuScenes ns(rc.dataroot, rc.version);
  const std::vector<Row> scenes = split_scenes(ns, split);
  const DatasetIndex index(ns, scenes, rc.frames);
  LoaderConfig loader_config = rc.loader;
  loader_config.cache_path = "";
  const FrameLoader loader(ns, index, loader_config);
  const DetectionGrid grid = DetectionGrid::from_voxels(rc.loader.voxels);
  const double height_prior = 1.6;

  DetectionResults results;
  results.meta = {{"use_camera", false}, {"use_lidar", true}, {"use_radar", false}, {"use_map", false}, {"use_external", false}};
  std::vector<ScoredBox> sys_pred, sys_gt;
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
      for (const Detection& d : detections)
        if (d.class_index == 0) sys_pred.push_back({frame_id, d.box, d.score});
      for (const BoxLabel& b : frame.labels)
        if (b.class_index == 0 && b.in_range) sys_gt.push_back({frame_id, BevBox{b.x, b.y, b.width, b.length, b.yaw}, 0});
      if (frame.frame.is_keyframe) {
        const std::string token = ns.token("sample", frame.frame.sample);
        results.sample_order.push_back(token);
        std::vector<ResultBox>& boxes = results.boxes[token];
        const double ego_yaw = frame.ego_to_global.yaw();
        for (const Detection& d : detections) {
          const Eigen::Vector3d g = frame.ego_to_global.apply(Eigen::Vector3d(d.box.x, d.box.y, height_prior / 2));
          const double yaw = d.box.yaw + ego_yaw;
          ResultBox r;
          r.translation = {g.x(), g.y(), g.z()};
          r.size = {d.box.width, d.box.length, height_prior};
          r.rotation = {std::cos(yaw / 2), 0, 0, std::sin(yaw / 2)};
          r.detection_name = rc.classes[size_t(d.class_index)];
          r.detection_score = d.score;
          r.attribute_name = r.detection_name == "car" ? "vehicle.parked" : "";
          boxes.push_back(r);
        }
      }
      progress.tick();
    }
  }
  progress.finish();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::filesystem::create_directories(options.out_dir);
  write_detection_results(options.out_dir + "/results_nusc_det.json", results);

  DetectionEvalConfig eval;
  eval.class_name = rc.classes[0];
  eval.bev_range_m = std::min({std::abs(rc.loader.voxels.x_min), rc.loader.voxels.x_max, std::abs(rc.loader.voxels.y_min), rc.loader.voxels.y_max});
  Json metrics = evaluate_detection_results(ns, split, scenes, results, eval);
  // The system metrics over every 10 Hz frame replace the keyframe-only ones.
  metrics["system"][eval.class_name] = system_metrics(sys_pred, sys_gt, eval.iou_thresholds);
  metrics["counts"]["frames_system"] = "every 10 Hz frame";
  metrics["counts"]["frames"] = frame_id;
  metrics["counts"]["system_gt"] = sys_gt.size();
  metrics["counts"]["system_predictions"] = sys_pred.size();
  metrics["checkpoint"] = {{"path", options.checkpoint}, {"step", meta.step}};
  metrics["inference"] = {{"frames", frame_id}, {"seconds", seconds}, {"frames_per_s", double(frame_id) / seconds}};
  const std::string path = options.out_dir + "/metrics.json";
  {
    std::ofstream out(path + ".tmp");
    out << metrics.dump(2) << "\n";
    out.close();
    PNP_CHECK(out, "cannot write ", path);
  }
  std::filesystem::rename(path + ".tmp", path);
  return metrics;
}

}  // namespace pnp
