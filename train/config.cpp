// Config defaults, checking and merging; see config.h.
#include "train/config.h"

#include <fstream>

#include "autograd/error.h"

namespace pnp {

Json default_detection_config() {
  return Json::parse(R"({
  "data": {
    "dataroot": "datasets/synth",
    "version": "v1.0-synth",
    "train_split": "synth_train",
    "val_split": "synth_val",
    "synth_scenes": 10,
    "synth_seed": 0,
    "frame_rate_hz": 10.0,
    "sweeps": 10,
    "min_distance_m": 1.0,
    "cache": ""
  },
  "voxels": {"x_range": [-50.0, 50.0], "y_range": [-50.0, 50.0], "z_range": [-3.0, 5.0], "size": [0.25, 0.25, 0.5]},
  "model": {
    "classes": ["car"],
    "backbone": {"stem_channels": [32, 32, 64], "scale_channels": [64, 64, 64], "cross_scale_modules": 3,
                 "output_channels": 64, "norm_groups": 8},
    "header": {"layers": 4, "channels": 64, "norm_groups": 8}
  },
  "targets": {"positive_iou": 0.9, "negative_iou": 0.4, "best_cell_positive": true},
  "loss": {"negative_ratio": 30.0, "min_negatives": 2000, "regression_weight": 1.0, "smooth_l1_beta": 0.1111111111111111},
  "decode": {"score_threshold": 0.05, "top_k": 500, "nms_iou": 0.1, "max_per_class": 50},
  "train": {
    "steps": 3600, "clip_length": 1, "lr": 0.001, "lr_milestones": [0.7, 0.9], "lr_decay": 0.1, "warmup_steps": 50,
    "grad_clip": 10.0, "seed": 0, "log_every": 10, "checkpoint_every": 600,
    "augment": {"enabled": true, "scale": [0.95, 1.05], "translate_xy_m": 1.0, "translate_z_m": 0.2, "rotate_deg": 45.0, "flip": true}
  }
})");
}

namespace {

std::string kind(const Json& v) {
  if (v.is_boolean()) return "a boolean";
  if (v.is_number_integer()) return "an integer";
  if (v.is_number()) return "a number";
  if (v.is_string()) return "a string";
  if (v.is_array()) return "a list";
  if (v.is_object()) return "an object";
  return "null";
}

// Checks `user` against `schema` (the defaults) and writes the merged value into `out`.
void merge(const Json& schema, const Json& user, Json& out, const std::string& path, const std::string& where) {
  for (auto it = user.begin(); it != user.end(); ++it) {
    const std::string key = path.empty() ? it.key() : path + "." + it.key();
    if (!it.key().empty() && it.key()[0] == '_') continue;  // comments
    PNP_CHECK(schema.contains(it.key()), where, ": unknown key '", key, "' (check its spelling; the keys and their defaults are in train/config.cpp)");
    const Json& d = schema[it.key()];
    const Json& v = it.value();
    if (d.is_object()) {
      PNP_CHECK(v.is_object(), where, ": '", key, "' must be an object, got ", kind(v));
      merge(d, v, out[it.key()], key, where);
      continue;
    }
    const bool ok = d.is_boolean() ? v.is_boolean()
                    : d.is_number_integer() ? v.is_number_integer()
                    : d.is_number() ? v.is_number()
                    : d.is_string() ? v.is_string()
                    : d.is_array() ? v.is_array()
                    : false;
    PNP_CHECK(ok, where, ": '", key, "' must be ", kind(d), ", got ", kind(v), " (", v.dump(), ")");
    if (d.is_array() && !d.empty())
      for (const Json& e : v) {
        const bool element_ok = d[0].is_number_integer() ? e.is_number_integer() : d[0].is_number() ? e.is_number() : d[0].is_string() ? e.is_string() : true;
        PNP_CHECK(element_ok, where, ": '", key, "' must be a list of ", kind(d[0]), "s, got an element ", e.dump());
      }
    out[it.key()] = v;
  }
}

template <size_t N>
std::array<int64_t, N> ints(const Json& v, const char* key) {
  PNP_CHECK(v.size() == N, "config: '", key, "' must have ", N, " entries");
  std::array<int64_t, N> out{};
  for (size_t i = 0; i < N; ++i) out[i] = v[i].get<int64_t>();
  return out;
}

std::array<double, 2> pair(const Json& v, const char* key) {
  PNP_CHECK(v.size() == 2, "config: '", key, "' must be [low, high]");
  return {v[0].get<double>(), v[1].get<double>()};
}

}  // namespace

Json merge_config(const Json& user, const std::string& where) {
  PNP_CHECK(user.is_object(), where, ": a config is a JSON object");
  Json out = default_detection_config();
  merge(default_detection_config(), user, out, "", where);
  return out;
}

Json load_config(const std::string& path) {
  std::ifstream in(path);
  PNP_CHECK(in, "config file not found: ", path);
  Json user;
  try {
    user = Json::parse(in);
  } catch (const Json::parse_error& e) {
    throw Error(detail::concat(path, ": malformed JSON at byte ", e.byte, ": ", e.what()));
  }
  return merge_config(user, path);
}

DetectionRunConfig detection_run_config(const Json& c) {
  DetectionRunConfig r;
  const Json& d = c["data"];
  r.dataroot = d["dataroot"].get<std::string>();
  r.version = d["version"];
  r.train_split = d["train_split"];
  r.val_split = d["val_split"];
  r.cache = d["cache"];
  r.synth_scenes = d["synth_scenes"];
  r.synth_seed = d["synth_seed"].get<uint64_t>();
  r.frames.frame_rate_hz = d["frame_rate_hz"];
  r.loader.sweeps.sweeps = d["sweeps"].get<int>();
  r.loader.sweeps.min_distance_m = d["min_distance_m"];
  r.loader.cache_path = r.cache;
  const Json& v = c["voxels"];
  const auto xr = pair(v["x_range"], "voxels.x_range"), yr = pair(v["y_range"], "voxels.y_range"), zr = pair(v["z_range"], "voxels.z_range");
  PNP_CHECK(v["size"].size() == 3, "config: 'voxels.size' must be [x, y, z]");
  VoxelGridConfig& g = r.loader.voxels;
  g.x_min = xr[0], g.x_max = xr[1], g.y_min = yr[0], g.y_max = yr[1], g.z_min = zr[0], g.z_max = zr[1];
  g.voxel_x = v["size"][0], g.voxel_y = v["size"][1], g.voxel_z = v["size"][2];
  g.sweeps = r.loader.sweeps.sweeps;
  g.validate();
  r.loader.labels.x_min = g.x_min, r.loader.labels.x_max = g.x_max, r.loader.labels.y_min = g.y_min, r.loader.labels.y_max = g.y_max;
  const Json& m = c["model"];
  for (const Json& name : m["classes"]) r.classes.push_back(name);
  PNP_CHECK(!r.classes.empty(), "config: 'model.classes' must name at least one class");
  r.loader.labels.classes = r.classes;
  const Json& b = m["backbone"];
  r.backbone.input_channels = g.channels();
  r.backbone.stem_channels = ints<3>(b["stem_channels"], "model.backbone.stem_channels");
  r.backbone.scale_channels = ints<3>(b["scale_channels"], "model.backbone.scale_channels");
  r.backbone.cross_scale_modules = b["cross_scale_modules"];
  r.backbone.output_channels = b["output_channels"];
  r.backbone.norm_groups = b["norm_groups"];
  r.backbone.validate();
  const Json& h = m["header"];
  r.header.layers = h["layers"], r.header.channels = h["channels"], r.header.norm_groups = h["norm_groups"];
  r.header.classes = int64_t(r.classes.size());
  r.header.validate();
  PNP_CHECK(g.rows() % 16 == 0 && g.columns() % 16 == 0, "config: the voxel grid (", g.rows(), " x ", g.columns(),
            ") must be divisible by 16; adjust voxels.x_range / y_range / size");
  const Json& t = c["targets"];
  r.targets.positive_iou = t["positive_iou"], r.targets.negative_iou = t["negative_iou"], r.targets.best_cell_positive = t["best_cell_positive"];
  const Json& l = c["loss"];
  r.loss.negative_ratio = l["negative_ratio"], r.loss.min_negatives = l["min_negatives"], r.loss.regression_weight = l["regression_weight"];
  r.loss.smooth_l1_beta = l["smooth_l1_beta"];
  const Json& dc = c["decode"];
  r.decode.score_threshold = dc["score_threshold"], r.decode.top_k = dc["top_k"], r.decode.nms_iou = dc["nms_iou"];
  r.decode.max_per_class = dc["max_per_class"];
  const Json& tr = c["train"];
  r.steps = tr["steps"], r.clip_length = tr["clip_length"], r.lr = tr["lr"], r.lr_decay = tr["lr_decay"];
  for (const Json& x : tr["lr_milestones"]) r.lr_milestones.push_back(x);
  r.warmup_steps = tr["warmup_steps"], r.grad_clip = tr["grad_clip"], r.seed = tr["seed"].get<uint64_t>();
  r.log_every = tr["log_every"], r.checkpoint_every = tr["checkpoint_every"];
  PNP_CHECK(r.steps >= 1 && r.clip_length >= 1 && r.log_every >= 1 && r.checkpoint_every >= 1,
            "config: train.steps, clip_length, log_every and checkpoint_every must be >= 1");
  PNP_CHECK(r.checkpoint_every % r.log_every == 0, "config: train.checkpoint_every (", r.checkpoint_every, ") must be a multiple of train.log_every (",
            r.log_every, ") so that a resumed run logs the same windows");
  for (double milestone : r.lr_milestones)
    PNP_CHECK(milestone > 0 && milestone < 1, "config: train.lr_milestones are fractions of the run in (0, 1), got ", milestone);
  PNP_CHECK(r.targets.negative_iou <= r.targets.positive_iou, "config: targets.negative_iou must not exceed targets.positive_iou");
  PNP_CHECK(r.decode.top_k >= 1 && r.decode.max_per_class >= 1, "config: decode.top_k and decode.max_per_class must be >= 1");
  PNP_CHECK(r.decode.score_threshold > 0 && r.decode.score_threshold < 1, "config: decode.score_threshold must be in (0, 1)");
  const Json& a = tr["augment"];
  r.augment.enabled = a["enabled"];
  const auto sc = pair(a["scale"], "train.augment.scale");
  r.augment.scale_min = sc[0], r.augment.scale_max = sc[1];
  r.augment.translate_xy_m = a["translate_xy_m"], r.augment.translate_z_m = a["translate_z_m"], r.augment.rotate_deg = a["rotate_deg"];
  r.augment.flip = a["flip"];
  return r;
}

}  // namespace pnp
