// pnp_track: a trained PnPNet over one scene, online, frame by frame in time order.
//   pnp_track --config C --checkpoint K --scene NAME [--dataroot D --version V] [--render DIR]
// prints one JSON line per 10 Hz frame to stdout:
//   {"frame": k, "token": lidar sample_data token, "sample_token": keyframe sample or null,
//    "timestamp": us, "tracks": [{"id", "class", "score", "length", "from_sot",
//      "box_ego": [x, y, width, length, yaw], "box_global": [...],
//      "forecast_ego": [[x, y] x 6], "forecast_global": [...]}]}
// (ego: the frame's ego coordinates; global: the dataset's map frame; forecasts every
// predict.step_s seconds up to predict.horizon_s). --render DIR writes DIR/frame_NNNN.png per frame
// and DIR/SCENE.gif of the whole scene (train/track_render.h). The dataset defaults to the config's.
#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "autograd/error.h"
#include "autograd/progress.h"
#include "autograd/runtime.h"
#include "data/clips.h"
#include "layers/checkpoint.h"
#include "train/build_info.h"
#include "train/clip_steps.h"
#include "train/config.h"
#include "train/detector_eval.h"
#include "train/track_render.h"

namespace {

struct TrackOptions {
  std::string config_path, checkpoint, dataroot, version, scene, render_dir;
  pnp::RenderOptions render;
};

nlohmann::ordered_json box_json(const pnp::BevBox& b) { return {b.x, b.y, b.width, b.length, b.yaw}; }

nlohmann::ordered_json track_json(const pnp::TrackReport& t, const pnp::RunConfig& rc) {
  nlohmann::ordered_json j{{"id", t.id},
                           {"class", rc.model.classes[size_t(t.class_index)]},
                           {"score", t.score},
                           {"length", t.length},
                           {"from_sot", t.from_sot},
                           {"box_ego", box_json(t.box_ego)},
                           {"box_global", box_json(t.box_world)}};
  j["forecast_ego"] = nlohmann::ordered_json::array();
  j["forecast_global"] = nlohmann::ordered_json::array();
  for (const auto& p : t.forecast_ego) j["forecast_ego"].push_back({p[0], p[1]});
  for (const auto& p : t.forecast_world) j["forecast_global"].push_back({p[0], p[1]});
  return j;
}

pnp::Row find_scene_or_list(const pnp::NuScenes& ns, const std::string& name) {
  const pnp::Row row = ns.find_scene(name);
  if (row != pnp::kNone) return row;
  std::string known;
  for (const pnp::SceneRow& s : ns.tables().scene) known += (known.empty() ? "" : ", ") + s.name;
  throw pnp::Error("--scene: no scene named '" + name + "' in " + ns.dataroot() + "/" + ns.version() + " (it has: " + known + ")");
}

int run(const TrackOptions& o) {
  const pnp::Json config = pnp::load_config(o.config_path);
  const pnp::RunConfig rc = pnp::run_config(config, o.config_path);
  PNP_CHECK(rc.model.kind == "pnpnet", o.config_path, ": model.kind is \"", rc.model.kind,
            "\": pnp_track runs PnPNet (for a detector, pnp_eval --tracker kf runs the KF baseline on it)");
  const pnp::NuScenes ns(o.dataroot.empty() ? rc.data.dataroot : o.dataroot, o.version.empty() ? rc.data.version : o.version);
  const pnp::Row scene = find_scene_or_list(ns, o.scene);
  pnp::Rng rng(0);
  pnp::PnPNet<float> model(rc.backbone(), rc.header(), rc.tracker_config(), rng);
  pnp::CheckpointMeta meta;
  pnp::load_checkpoint<float>(o.checkpoint, model, nullptr, &meta, true);
  pnp::check_trained_config(meta, config, o.checkpoint, o.config_path);
  model.eval();
  const pnp::DatasetIndex index(ns, {scene}, rc.frames());
  pnp::LoaderConfig loader_config = rc.loader();
  loader_config.cache_path = "";
  const pnp::FrameLoader loader(ns, index, loader_config);
  pnp::OnlinePnPNet<float> pnpnet(model, rc.detection_grid(), rc.decode, rc.predict.step_s);
  pnp::RenderOptions render = o.render;
  render.forecast_step_s = rc.predict.step_s;
  pnp::TrackHistory history(size_t(std::lround(render.trail_s * rc.data.frame_rate_hz)));
  std::vector<pnp::Image> pictures;
  if (!o.render_dir.empty()) std::filesystem::create_directories(o.render_dir);
  const int32_t frames = int32_t(index.scenes[0].frames.size());
  pnp::ProgressBar progress("pnp_track", frames, "frames", false);
  for (int32_t f = 0; f < frames; ++f) {
    const pnp::ClipFrame frame = loader.load(0, f, pnp::Augmentation{});
    const pnp::TrackerFrame info = pnp::online_tracker_frame(frame, f == 0);
    const std::vector<pnp::TrackReport> tracks = pnpnet.step(frame.voxels, info);
    nlohmann::ordered_json line{{"frame", f},
                                {"token", ns.token("sample_data", frame.frame.sample_data)},
                                {"sample_token", frame.frame.is_keyframe ? nlohmann::ordered_json(ns.token("sample", frame.frame.sample))
                                                                         : nlohmann::ordered_json()},
                                {"timestamp", frame.frame.timestamp}};
    line["tracks"] = nlohmann::ordered_json::array();
    for (const pnp::TrackReport& t : tracks) line["tracks"].push_back(track_json(t, rc));
    std::printf("%s\n", line.dump().c_str());
    history.add(tracks);
    if (!o.render_dir.empty()) {
      pnp::Tensor<float> points;
      pnp::IndexTensor sweep;
      loader.points(0, f, points, sweep);
      char title[160], name[32];
      std::snprintf(title, sizeof title, "%s frame %d  t=%.1f s  %zu tracks", o.scene.c_str(), f,
                    1e-6 * double(frame.frame.timestamp - index.scenes[0].frames.front().timestamp), tracks.size());
      pictures.push_back(pnp::render_tracking_frame(points, frame.labels, tracks, history, info.to_world.inverse(), title, render));
      std::snprintf(name, sizeof name, "/frame_%04d.png", f);
      pictures.back().save_png(o.render_dir + name);
    }
    progress.tick();
  }
  progress.finish();
  if (!pictures.empty()) {
    const std::string gif = o.render_dir + "/" + o.scene + ".gif";
    pnp::write_gif(gif, pictures, int(std::lround(100.0 / rc.data.frame_rate_hz)));
    std::fprintf(stderr, "pnp_track: wrote %d frames and %s\n", frames, gif.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pnp_track: a trained PnPNet over one scene, online; a JSON line per frame"};
  TrackOptions o;
  app.add_option("--config", o.config_path, "the training config of the checkpoint")->required();
  app.add_option("--checkpoint", o.checkpoint, "a PnPNet checkpoint from pnp_train")->required();
  app.add_option("--scene", o.scene, "scene name")->required();
  app.add_option("--dataroot", o.dataroot, "dataset root (default: the config's)");
  app.add_option("--version", o.version, "VERSION folder (default: the config's)");
  app.add_option("--render", o.render_dir, "write a BEV PNG per frame and a GIF of the scene into this folder");
  app.add_option("--range", o.render.range_m, "render: metres from the ego to the picture's edge");
  app.add_option("--pixels", o.render.pixels, "render: picture width and height");
  app.add_option("--trail", o.render.trail_s, "render: seconds of history drawn behind each track");
  app.set_version_flag("--build-info", pnp::build_info_line("pnp_track"),
                       "print the version, the git commit and the build's options, and exit");
  CLI11_PARSE(app, argc, argv);
  pnp::runtime_init();
  try {
    return run(o);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pnp_track: %s\n", e.what());
    return 1;
  }
}
