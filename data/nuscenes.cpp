// Loading and resolving the 13 nuScenes tables; see nuscenes.h.
//
// Two phases. (1) Every table is parsed on its own (in parallel): rows go into their structs and
// every reference field's token into a RefColumn of compact keys. (2) Once all tables are read
// and their token indexes built, each RefColumn is resolved into the rows' Row fields; the first
// token that resolves to nothing stops loading with a message naming file, row, field and token.
#include "data/nuscenes.h"

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <thread>

#include "autograd/error.h"
#include "data/json_rows.h"

namespace pnp {

bool TokenColumn::parse_hex(std::string_view token, TokenKey& key) {
  if (token.size() != 32) return false;
  uint64_t words[2] = {0, 0};
  for (size_t i = 0; i < 32; ++i) {
    const char c = token[i];
    uint64_t v;
    if (c >= '0' && c <= '9')
      v = uint64_t(c - '0');
    else if (c >= 'a' && c <= 'f')
      v = uint64_t(c - 'a' + 10);
    else
      return false;
    words[i / 16] = (words[i / 16] << 4) | v;
  }
  key = {words[0], words[1]};
  return true;
}

std::string TokenColumn::token(Row row) const {
  auto plain = plain_token_.find(row);
  if (plain != plain_token_.end()) return plain->second;
  return hex_string(hex_[size_t(row)]);
}

std::string TokenColumn::hex_string(const TokenKey& k) {
  static const char* digits = "0123456789abcdef";
  std::string out(32, '0');
  for (int i = 0; i < 16; ++i) {
    out[size_t(15 - i)] = digits[(k.hi >> (4 * i)) & 15];
    out[size_t(31 - i)] = digits[(k.lo >> (4 * i)) & 15];
  }
  return out;
}

void TokenColumn::add(std::string_view token) {
  const Row row = Row(hex_.size());
  TokenKey key;
  if (parse_hex(token, key)) {
    hex_.push_back(key);
    return;
  }
  hex_.push_back({});
  if (!plain_.emplace(std::string(token), row).second && duplicate_.empty())
    duplicate_ = detail::concat("duplicate token '", token, "' (rows ", plain_[std::string(token)], " and ", row, ")");
  plain_token_.emplace(row, std::string(token));
}

std::string TokenColumn::finalize() {
  size_t capacity = 16;
  while (capacity < 2 * hex_.size()) capacity *= 2;
  slots_.assign(capacity, kNone);
  const size_t mask = capacity - 1;
  for (Row r = 0; r < Row(hex_.size()); ++r) {
    if (!plain_token_.empty() && plain_token_.count(r)) continue;
    const TokenKey& key = hex_[size_t(r)];
    for (size_t slot = size_t(key.lo ^ (key.hi >> 7)) & mask;; slot = (slot + 1) & mask) {
      if (slots_[slot] == kNone) {
        slots_[slot] = r;
        break;
      }
      if (hex_[size_t(slots_[slot])] == key) {
        if (duplicate_.empty()) duplicate_ = detail::concat("duplicate token '", token(r), "' (rows ", slots_[slot], " and ", r, ")");
        break;
      }
    }
  }
  return duplicate_;
}

Row TokenColumn::find_key(const TokenKey& key) const {
  if (slots_.empty()) return kNone;
  const size_t mask = slots_.size() - 1;
  for (size_t slot = size_t(key.lo ^ (key.hi >> 7)) & mask;; slot = (slot + 1) & mask) {
    const Row r = slots_[slot];
    if (r == kNone) return kNone;
    if (hex_[size_t(r)] == key) return r;  // only hex rows are in the slots
  }
}

Row TokenColumn::find(std::string_view token) const {
  TokenKey key;
  if (parse_hex(token, key)) return find_key(key);
  auto it = plain_.find(std::string(token));
  return it == plain_.end() ? kNone : it->second;
}

const std::vector<std::string>& nuscenes_table_names() {
  static const std::vector<std::string> names = {"sensor",   "calibrated_sensor", "ego_pose",         "log",      "map",
                                                 "category", "attribute",         "visibility",       "instance", "scene",
                                                 "sample",   "sample_data",       "sample_annotation"};
  return names;
}

namespace {

// The tokens one reference field of a table names, row by row, until they can be resolved.
struct RefColumn {
  struct Entry {
    TokenKey key;   // the token when it is hex
    Row row;        // the referring row
    int32_t plain;  // index into `plain` for other tokens, -1 for hex
  };
  std::string table, field, target;
  std::function<void(Row row, Row target)> assign;
  std::vector<Entry> entries;
  std::vector<std::string> plain;

  void push(Row row, const std::string& token) {
    if (token.empty()) return;  // "" = none
    Entry e{{}, row, -1};
    if (!TokenColumn::parse_hex(token, e.key)) {
      e.plain = int32_t(plain.size());
      plain.push_back(token);
    }
    entries.push_back(e);
  }
};

std::array<double, 3> vec3(const JsonRow& row, std::string_view key) {
  const auto& v = row.numbers(key, 3);
  return {v[0], v[1], v[2]};
}

std::array<double, 4> quat(const JsonRow& row, std::string_view key) {
  const auto& v = row.numbers(key, 4);
  return {v[0], v[1], v[2], v[3]};
}

int32_t int32_field(const JsonRow& row, std::string_view key) {
  const int64_t v = row.integer(key);
  PNP_CHECK(v >= INT32_MIN && v <= INT32_MAX, row.where(), ": field '", key, "' = ", v, " is out of range");
  return int32_t(v);
}

}  // namespace

NuScenes::NuScenes(std::string dataroot, std::string version) : dataroot_(std::move(dataroot)), version_(std::move(version)) {
  const std::string folder = dataroot_ + "/" + version_;
  PNP_CHECK(std::filesystem::is_directory(folder), "nuScenes version folder not found: ", folder,
            " (expected DATAROOT/VERSION/*.json; check --dataroot and --version, e.g. v1.0-mini)");
  auto path = [&](const std::string& table) { return folder + "/" + table + ".json"; };
  for (const std::string& name : nuscenes_table_names())
    PNP_CHECK(std::filesystem::exists(path(name)), "nuScenes table missing: ", path(name),
              " (a nuScenes VERSION folder holds all 13 tables: sensor, calibrated_sensor, ego_pose, log, map, category, "
              "attribute, visibility, instance, scene, sample, sample_data, sample_annotation; check --dataroot and --version)");
  for (const std::string& name : nuscenes_table_names()) tokens_[name];  // the map's nodes exist before the threads start
  NuScenesTables& t = tables_;

  // Reference columns, filled by the parsers and resolved afterwards.
  std::vector<std::unique_ptr<RefColumn>> refs;
  auto ref_column = [&](const std::string& table, const std::string& field, const std::string& target,
                        std::function<void(Row, Row)> assign) {
    refs.push_back(std::make_unique<RefColumn>());
    RefColumn& r = *refs.back();
    r.table = table;
    r.field = field;
    r.target = target;
    r.assign = std::move(assign);
    return &r;
  };
  auto at = [](auto& vec, Row r) -> auto& { return vec[size_t(r)]; };
  RefColumn* calib_sensor =
      ref_column("calibrated_sensor", "sensor_token", "sensor", [&](Row i, Row r) { at(t.calibrated_sensor, i).sensor = r; });
  RefColumn* map_logs = ref_column("map", "log_tokens", "log", [&](Row i, Row r) { at(t.map, i).logs.push_back(r); });
  RefColumn* inst_category = ref_column("instance", "category_token", "category", [&](Row i, Row r) { at(t.instance, i).category = r; });
  RefColumn* inst_first =
      ref_column("instance", "first_annotation_token", "sample_annotation", [&](Row i, Row r) { at(t.instance, i).first_annotation = r; });
  RefColumn* inst_last =
      ref_column("instance", "last_annotation_token", "sample_annotation", [&](Row i, Row r) { at(t.instance, i).last_annotation = r; });
  RefColumn* scene_log = ref_column("scene", "log_token", "log", [&](Row i, Row r) { at(t.scene, i).log = r; });
  RefColumn* scene_first = ref_column("scene", "first_sample_token", "sample", [&](Row i, Row r) { at(t.scene, i).first_sample = r; });
  RefColumn* scene_last = ref_column("scene", "last_sample_token", "sample", [&](Row i, Row r) { at(t.scene, i).last_sample = r; });
  RefColumn* sample_scene = ref_column("sample", "scene_token", "scene", [&](Row i, Row r) { at(t.sample, i).scene = r; });
  RefColumn* sample_prev = ref_column("sample", "prev", "sample", [&](Row i, Row r) { at(t.sample, i).prev = r; });
  RefColumn* sample_next = ref_column("sample", "next", "sample", [&](Row i, Row r) { at(t.sample, i).next = r; });
  RefColumn* sd_sample = ref_column("sample_data", "sample_token", "sample", [&](Row i, Row r) { at(t.sample_data, i).sample = r; });
  RefColumn* sd_ego = ref_column("sample_data", "ego_pose_token", "ego_pose", [&](Row i, Row r) { at(t.sample_data, i).ego_pose = r; });
  RefColumn* sd_calib = ref_column("sample_data", "calibrated_sensor_token", "calibrated_sensor",
                                   [&](Row i, Row r) { at(t.sample_data, i).calibrated_sensor = r; });
  RefColumn* sd_prev = ref_column("sample_data", "prev", "sample_data", [&](Row i, Row r) { at(t.sample_data, i).prev = r; });
  RefColumn* sd_next = ref_column("sample_data", "next", "sample_data", [&](Row i, Row r) { at(t.sample_data, i).next = r; });
  RefColumn* ann_sample =
      ref_column("sample_annotation", "sample_token", "sample", [&](Row i, Row r) { at(t.sample_annotation, i).sample = r; });
  RefColumn* ann_instance =
      ref_column("sample_annotation", "instance_token", "instance", [&](Row i, Row r) { at(t.sample_annotation, i).instance = r; });
  RefColumn* ann_visibility =
      ref_column("sample_annotation", "visibility_token", "visibility", [&](Row i, Row r) { at(t.sample_annotation, i).visibility = r; });
  RefColumn* ann_attributes = ref_column("sample_annotation", "attribute_tokens", "attribute", [&](Row i, Row r) {
    SampleAnnotationRow& a = at(t.sample_annotation, i);
    if (a.attribute_count < 2) a.attributes[size_t(a.attribute_count)] = r;
    ++a.attribute_count;
  });
  RefColumn* ann_prev =
      ref_column("sample_annotation", "prev", "sample_annotation", [&](Row i, Row r) { at(t.sample_annotation, i).prev = r; });
  RefColumn* ann_next =
      ref_column("sample_annotation", "next", "sample_annotation", [&](Row i, Row r) { at(t.sample_annotation, i).next = r; });

  // Phase 1: one parser per table; each touches only its own vectors and RefColumns.
  std::map<std::string, std::function<void(const JsonRow&, Row)>> parsers;
  parsers["sensor"] = [&](const JsonRow& r, Row) { t.sensor.push_back({r.string("channel"), r.string("modality")}); };
  parsers["calibrated_sensor"] = [&](const JsonRow& r, Row row) {
    CalibratedSensorRow c;
    calib_sensor->push(row, r.string("sensor_token"));
    c.pose = {vec3(r, "translation"), quat(r, "rotation")};
    c.camera_intrinsic = r.numbers("camera_intrinsic");
    t.calibrated_sensor.push_back(std::move(c));
  };
  parsers["ego_pose"] = [&](const JsonRow& r, Row) {
    t.ego_pose.push_back({{vec3(r, "translation"), quat(r, "rotation")}, r.integer("timestamp")});
  };
  parsers["log"] = [&](const JsonRow& r, Row) {
    t.log.push_back({r.string("logfile"), r.string("vehicle"), r.string("date_captured"), r.string("location")});
  };
  parsers["map"] = [&](const JsonRow& r, Row row) {
    MapRow m;
    for (const std::string& log : r.strings("log_tokens")) {
      PNP_CHECK(!log.empty(), r.where(), ": field 'log_tokens' holds an empty token");
      map_logs->push(row, log);
    }
    m.category = r.string("category");
    m.filename = r.string("filename");
    t.map.push_back(std::move(m));
  };
  parsers["category"] = [&](const JsonRow& r, Row) { t.category.push_back({r.string("name"), r.string("description")}); };
  parsers["attribute"] = [&](const JsonRow& r, Row) { t.attribute.push_back({r.string("name"), r.string("description")}); };
  parsers["visibility"] = [&](const JsonRow& r, Row) { t.visibility.push_back({r.string("level"), r.string("description")}); };
  auto required = [](const JsonRow& r, const char* field) -> const std::string& {
    const std::string& v = r.string(field);
    PNP_CHECK(!v.empty(), r.where(), ": field '", field, "' is empty (it must name a row)");
    return v;
  };
  parsers["instance"] = [&](const JsonRow& r, Row row) {
    InstanceRow i;
    inst_category->push(row, required(r, "category_token"));
    i.nbr_annotations = int32_field(r, "nbr_annotations");
    inst_first->push(row, r.string("first_annotation_token"));
    inst_last->push(row, r.string("last_annotation_token"));
    t.instance.push_back(i);
  };
  parsers["scene"] = [&](const JsonRow& r, Row row) {
    SceneRow s;
    s.name = r.string("name");
    s.description = r.string("description");
    scene_log->push(row, required(r, "log_token"));
    s.nbr_samples = int32_field(r, "nbr_samples");
    scene_first->push(row, r.string("first_sample_token"));
    scene_last->push(row, r.string("last_sample_token"));
    t.scene.push_back(std::move(s));
  };
  parsers["sample"] = [&](const JsonRow& r, Row row) {
    SampleRow s;
    s.timestamp = r.integer("timestamp");
    sample_scene->push(row, required(r, "scene_token"));
    sample_prev->push(row, r.string("prev"));
    sample_next->push(row, r.string("next"));
    t.sample.push_back(s);
  };
  parsers["sample_data"] = [&](const JsonRow& r, Row row) {
    SampleDataRow d;
    sd_sample->push(row, required(r, "sample_token"));
    sd_ego->push(row, required(r, "ego_pose_token"));
    sd_calib->push(row, required(r, "calibrated_sensor_token"));
    d.timestamp = r.integer("timestamp");
    d.width = int32_field(r, "width");
    d.height = int32_field(r, "height");
    d.is_key_frame = r.boolean("is_key_frame");
    const std::string& filename = r.string("filename");
    d.filename_offset = filenames_.size();
    d.filename_length = uint32_t(filename.size());
    filenames_ += filename;
    const std::string& format = r.string("fileformat");
    auto f = std::find(fileformats_.begin(), fileformats_.end(), format);
    d.fileformat = uint8_t(f - fileformats_.begin());
    if (f == fileformats_.end()) {
      PNP_CHECK(fileformats_.size() < 255, r.where(), ": more than 255 distinct fileformat values");
      fileformats_.push_back(format);
    }
    sd_prev->push(row, r.string("prev"));
    sd_next->push(row, r.string("next"));
    t.sample_data.push_back(d);
  };
  parsers["sample_annotation"] = [&](const JsonRow& r, Row row) {
    SampleAnnotationRow a;
    ann_sample->push(row, required(r, "sample_token"));
    ann_instance->push(row, required(r, "instance_token"));
    ann_visibility->push(row, r.string("visibility_token"));
    for (const std::string& attr : r.strings("attribute_tokens")) {
      PNP_CHECK(!attr.empty(), r.where(), ": field 'attribute_tokens' holds an empty token");
      ann_attributes->push(row, attr);
    }
    a.translation = vec3(r, "translation");
    a.size = vec3(r, "size");
    a.rotation = quat(r, "rotation");
    a.num_lidar_pts = int32_field(r, "num_lidar_pts");
    a.num_radar_pts = int32_field(r, "num_radar_pts");
    ann_prev->push(row, r.string("prev"));
    ann_next->push(row, r.string("next"));
    t.sample_annotation.push_back(a);
  };

  // Largest tables first, handed out to two workers; the first error (in table order) is thrown.
  const std::vector<std::string> order = {
      "sample_data", "sample_annotation", "ego_pose",  "instance",   "sample", "calibrated_sensor", "scene", "log",
      "map",         "category",          "attribute", "visibility", "sensor"};
  std::map<std::string, std::string> errors;
  std::mutex errors_mutex;
  std::atomic<size_t> next_table{0};
  auto worker = [&] {
    for (size_t i; (i = next_table.fetch_add(1)) < order.size();) {
      const std::string& name = order[i];
      try {
        TokenColumn& column = tokens_.at(name);
        read_json_rows(path(name), [&](const JsonRow& row) {
          column.add(row.string("token"));
          parsers.at(name)(row, Row(row.index()));
        });
        const std::string duplicate = column.finalize();
        PNP_CHECK(duplicate.empty(), path(name), ": ", duplicate, " (each token must be unique in its table)");
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(errors_mutex);
        errors[name] = e.what();
      }
    }
  };
  {
    std::thread second(worker);
    worker();
    second.join();
  }
  for (const std::string& name : nuscenes_table_names())
    if (errors.count(name)) throw Error(errors[name]);

  // Phase 2: resolve every reference (lookups in parallel, then the assignments in entry order).
  for (const auto& ref : refs) {
    const TokenColumn& target = tokens_.at(ref->target);
    const int64_t n = int64_t(ref->entries.size());
    std::vector<Row> resolved(static_cast<size_t>(n));
#pragma omp parallel for schedule(static)
    for (int64_t i = 0; i < n; ++i) {
      const RefColumn::Entry& e = ref->entries[size_t(i)];
      resolved[size_t(i)] = e.plain < 0 ? target.find_key(e.key) : target.find(ref->plain[size_t(e.plain)]);
    }
    for (int64_t i = 0; i < n; ++i) {
      const RefColumn::Entry& e = ref->entries[size_t(i)];
      if (resolved[size_t(i)] == kNone) {
        const std::string token = e.plain >= 0 ? ref->plain[size_t(e.plain)] : TokenColumn::hex_string(e.key);
        throw Error(detail::concat(path(ref->table), " row ", e.row, " (token ", tokens_.at(ref->table).token(e.row), "): field '",
                                   ref->field, "' = '", token, "' refers to no row of ", path(ref->target)));
      }
      ref->assign(e.row, resolved[size_t(i)]);
    }
    ref->entries = {};
    ref->plain = {};
  }

  // Reverse indexes.
  sample_keyframes_.assign(t.sample.size(), {});
  sample_annotations_.assign(t.sample.size(), {});
  for (Row i = 0; i < Row(t.sample_data.size()); ++i)
    if (t.sample_data[size_t(i)].is_key_frame) sample_keyframes_[size_t(t.sample_data[size_t(i)].sample)].push_back(i);
  for (Row i = 0; i < Row(t.sample_annotation.size()); ++i) sample_annotations_[size_t(t.sample_annotation[size_t(i)].sample)].push_back(i);
  for (Row i = 0; i < Row(t.scene.size()); ++i) {
    const bool fresh = scene_by_name_.emplace(t.scene[size_t(i)].name, i).second;
    PNP_CHECK(fresh, path("scene"), " row ", i, ": scene name '", t.scene[size_t(i)].name, "' appears twice");
  }
}

const TokenColumn& NuScenes::column(std::string_view table) const {
  auto it = tokens_.find(std::string(table));
  PNP_CHECK(it != tokens_.end(), "NuScenes: no table named '", table, "'");
  return it->second;
}

std::string NuScenes::token(std::string_view table, Row row) const { return column(table).token(row); }
Row NuScenes::find(std::string_view table, std::string_view token) const { return column(table).find(token); }
Row NuScenes::find_scene(std::string_view name) const {
  auto it = scene_by_name_.find(std::string(name));
  return it == scene_by_name_.end() ? kNone : it->second;
}

std::string_view NuScenes::filename(Row sample_data) const {
  const SampleDataRow& d = tables_.sample_data[size_t(sample_data)];
  return std::string_view(filenames_).substr(d.filename_offset, d.filename_length);
}

const std::string& NuScenes::fileformat(Row sample_data) const { return fileformats_[tables_.sample_data[size_t(sample_data)].fileformat]; }

const std::string& NuScenes::channel(Row sample_data) const {
  const Row cs = tables_.sample_data[size_t(sample_data)].calibrated_sensor;
  return tables_.sensor[size_t(tables_.calibrated_sensor[size_t(cs)].sensor)].channel;
}

Row NuScenes::keyframe_of(Row sample, std::string_view channel_name) const {
  for (Row sd : sample_keyframes_[size_t(sample)])
    if (channel(sd) == channel_name) return sd;
  return kNone;
}

std::vector<Row> NuScenes::scene_samples(Row scene) const {
  std::vector<Row> out;
  const size_t limit = tables_.sample.size();
  for (Row s = tables_.scene[size_t(scene)].first_sample; s != kNone; s = tables_.sample[size_t(s)].next) {
    PNP_CHECK(out.size() < limit, "scene '", tables_.scene[size_t(scene)].name, "': its sample chain loops (check with pnp_data check)");
    out.push_back(s);
    if (s == tables_.scene[size_t(scene)].last_sample) break;
  }
  return out;
}

}  // namespace pnp
