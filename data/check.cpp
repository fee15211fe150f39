// The dataset check; see check.h.
#include "data/check.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <unordered_map>

#include "autograd/error.h"
#include "data/json_rows.h"
#include "data/nuscenes.h"

namespace pnp {

namespace {

namespace fs = std::filesystem;

// What a field must be. Ref fields name a target table; "" is accepted where nullable.
enum class Type { String, Integer, Number, Bool, Vec3, Quat, Numbers, Strings, Ref, NullableRef, Refs };
struct FieldSpec {
  const char* name;
  Type type;
  const char* target = "";
  int slot = -1;
};

struct Record {
  std::array<Row, 5> ref{kNone, kNone, kNone, kNone, kNone};
  int64_t timestamp = 0, count = 0;
  bool flag = false;
  std::string text, text2;
  std::vector<Row> list;
};

struct TableSpec {
  std::string name;
  std::vector<FieldSpec> fields;
};

// Slots: the ref[] entries a table's checks use below.
const std::vector<TableSpec>& specs() {
  static const std::vector<TableSpec> s = {
      {"sensor", {{"channel", Type::String}, {"modality", Type::String}}},
      {"calibrated_sensor",
       {{"sensor_token", Type::Ref, "sensor", 0},
        {"translation", Type::Vec3},
        {"rotation", Type::Quat},
        {"camera_intrinsic", Type::Numbers}}},
      {"ego_pose", {{"translation", Type::Vec3}, {"rotation", Type::Quat}, {"timestamp", Type::Integer}}},
      {"log", {{"logfile", Type::String}, {"vehicle", Type::String}, {"date_captured", Type::String}, {"location", Type::String}}},
      {"map", {{"log_tokens", Type::Refs, "log"}, {"category", Type::String}, {"filename", Type::String}}},
      {"category", {{"name", Type::String}, {"description", Type::String}}},
      {"attribute", {{"name", Type::String}, {"description", Type::String}}},
      {"visibility", {{"level", Type::String}, {"description", Type::String}}},
      {"instance",
       {{"category_token", Type::Ref, "category", 0},
        {"nbr_annotations", Type::Integer},
        {"first_annotation_token", Type::Ref, "sample_annotation", 1},
        {"last_annotation_token", Type::Ref, "sample_annotation", 2}}},
      {"scene",
       {{"name", Type::String},
        {"description", Type::String},
        {"log_token", Type::Ref, "log", 0},
        {"nbr_samples", Type::Integer},
        {"first_sample_token", Type::Ref, "sample", 1},
        {"last_sample_token", Type::Ref, "sample", 2}}},
      {"sample",
       {{"timestamp", Type::Integer},
        {"scene_token", Type::Ref, "scene", 0},
        {"prev", Type::NullableRef, "sample", 1},
        {"next", Type::NullableRef, "sample", 2}}},
      {"sample_data",
       {{"sample_token", Type::Ref, "sample", 0},
        {"ego_pose_token", Type::Ref, "ego_pose", 3},
        {"calibrated_sensor_token", Type::Ref, "calibrated_sensor", 4},
        {"timestamp", Type::Integer},
        {"fileformat", Type::String},
        {"is_key_frame", Type::Bool},
        {"height", Type::Integer},
        {"width", Type::Integer},
        {"filename", Type::String},
        {"prev", Type::NullableRef, "sample_data", 1},
        {"next", Type::NullableRef, "sample_data", 2}}},
      {"sample_annotation",
       {{"sample_token", Type::Ref, "sample", 0},
        {"instance_token", Type::Ref, "instance", 3},
        {"visibility_token", Type::Ref, "visibility", 4},
        {"attribute_tokens", Type::Refs, "attribute"},
        {"translation", Type::Vec3},
        {"size", Type::Vec3},
        {"rotation", Type::Quat},
        {"num_lidar_pts", Type::Integer},
        {"num_radar_pts", Type::Integer},
        {"prev", Type::NullableRef, "sample_annotation", 1},
        {"next", Type::NullableRef, "sample_annotation", 2}}},
  };
  return s;
}

class Checker {
 public:
  Checker(std::string dataroot, std::string version, const CheckOptions& options)
      : root_(std::move(dataroot)), folder_(root_ + "/" + version), options_(options) {}

  CheckReport run() {
    if (!fs::is_directory(folder_)) {
      problem("version folder not found: " + folder_);
      return std::move(report_);
    }
    for (const TableSpec& t : specs()) collect_tokens(t);
    for (const TableSpec& t : specs()) read_fields(t);
    check_chains();
    if (options_.check_files) check_lidar_files();
    return std::move(report_);
  }

 private:
  std::string path(const std::string& table) const { return folder_ + "/" + table + ".json"; }
  void problem(const std::string& p) {
    if (report_.problems.size() < options_.max_problems)
      report_.problems.push_back(p);
    else if (report_.problems.size() == options_.max_problems)
      report_.problems.push_back("... more problems not listed");
  }
  bool usable(const std::string& table) const { return usable_.count(table) && usable_.at(table); }

  void collect_tokens(const TableSpec& t) {
    usable_[t.name] = false;
    if (!fs::exists(path(t.name))) {
      problem("table missing: " + path(t.name));
      return;
    }
    auto& tokens = tokens_[t.name];
    auto& names = token_of_[t.name];
    try {
      read_json_rows(path(t.name), [&](const JsonRow& row) {
        try {
          const std::string& token = row.string("token");
          auto [it, fresh] = tokens.emplace(token, Row(names.size()));
          if (!fresh) problem(row.where() + ": duplicate token");
          names.push_back(&it->first);
        } catch (const Error& e) {
          problem(e.what());
          names.push_back(&tokens.emplace("\x01row" + std::to_string(row.index()), Row(names.size())).first->first);
        }
      });
      usable_[t.name] = true;
    } catch (const Error& e) {
      problem(e.what());
    }
  }

  Row resolve(const JsonRow& row, const FieldSpec& f, const std::string& token) {
    if (token.empty() && f.type != Type::Ref) return kNone;
    if (!usable(f.target)) return kNone;  // already reported
    auto it = tokens_[f.target].find(token);
    if (it == tokens_[f.target].end()) {
      problem(row.where() + ": field '" + f.name + "' = '" + token + "' refers to no row of " + path(f.target));
      return kNone;
    }
    return it->second;
  }

  void read_fields(const TableSpec& t) {
    if (!usable(t.name)) return;
    auto& records = records_[t.name];
    read_json_rows(path(t.name), [&](const JsonRow& row) {
      ++report_.rows;
      Record rec;
      for (const FieldSpec& f : t.fields) {
        try {
          switch (f.type) {
            case Type::String: {
              const std::string& v = row.string(f.name);
              if (std::string(f.name) == "filename" || std::string(f.name) == "name" || std::string(f.name) == "modality") rec.text = v;
              if (std::string(f.name) == "channel") rec.text2 = v;
              break;
            }
            case Type::Integer: {
              const int64_t v = row.integer(f.name);
              if (std::string(f.name) == "timestamp")
                rec.timestamp = v;
              else
                rec.count = v;
              break;
            }
            case Type::Number:
              row.number(f.name);
              break;
            case Type::Bool:
              rec.flag = row.boolean(f.name);
              break;
            case Type::Vec3:
              check_finite(row, f.name, row.numbers(f.name, 3));
              break;
            case Type::Quat: {
              const auto& q = row.numbers(f.name, 4);
              check_finite(row, f.name, q);
              const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
              if (std::abs(n - 1) > 1e-3)
                problem(row.where() + ": field '" + f.name + "' is not a unit quaternion (norm " + std::to_string(n) + ")");
              break;
            }
            case Type::Numbers:
              row.numbers(f.name);
              break;
            case Type::Strings:
              row.strings(f.name);
              break;
            case Type::Ref:
            case Type::NullableRef:
              rec.ref[size_t(f.slot)] = resolve(row, f, row.string(f.name));
              break;
            case Type::Refs:
              for (const std::string& tok : row.strings(f.name)) rec.list.push_back(resolve(row, f, tok));
              break;
          }
        } catch (const Error& e) {
          problem(e.what());
        }
      }
      records.push_back(std::move(rec));
    });
  }

  void check_finite(const JsonRow& row, const char* field, const std::vector<double>& v) {
    for (double x : v)
      if (!std::isfinite(x)) {
        problem(row.where() + ": field '" + field + "' has a non-finite value");
        return;
      }
  }

  std::string where(const std::string& table, Row r) const {
    const auto& names = token_of_.at(table);
    if (size_t(r) < names.size()) return path(table) + " row " + std::to_string(r) + " (token " + *names[size_t(r)] + ")";
    return path(table) + " row " + std::to_string(r);
  }

  // prev/next (slots 1, 2) mutual; timestamps increase; `group(r)` constant along the chain.
  void check_links(const std::string& table, const std::function<int64_t(Row)>& group, const std::function<int64_t(Row)>& time) {
    if (!records_.count(table)) return;
    const auto& rec = records_[table];
    for (Row r = 0; r < Row(rec.size()); ++r) {
      const Row next = rec[size_t(r)].ref[2], prev = rec[size_t(r)].ref[1];
      if (next != kNone) {
        if (rec[size_t(next)].ref[1] != r) problem(where(table, r) + ": its next row does not name it as prev (broken chain)");
        if (group(next) != group(r)) problem(where(table, r) + ": its next row belongs to another scene / sensor / instance");
        if (time && time(next) <= time(r)) problem(where(table, r) + ": timestamps do not increase along next");
      }
      if (prev != kNone && rec[size_t(prev)].ref[2] != r)
        problem(where(table, r) + ": its prev row does not name it as next (broken chain)");
    }
  }

  // Walks next from `first`; returns the rows, stopping (and reporting) on a loop.
  std::vector<Row> walk(const std::string& table, Row first, const std::string& owner) {
    std::vector<Row> out;
    const auto& rec = records_[table];
    for (Row r = first; r != kNone; r = rec[size_t(r)].ref[2]) {
      if (out.size() > rec.size()) {
        problem(owner + ": the " + table + " chain loops");
        break;
      }
      out.push_back(r);
    }
    return out;
  }

  void check_chains() {
    const bool have = usable("sample") && usable("sample_data") && usable("sample_annotation") && usable("scene") && usable("instance") &&
                      usable("calibrated_sensor") && usable("sensor");
    if (!have) return;
    auto& sample = records_["sample"];
    auto& sd = records_["sample_data"];
    auto& ann = records_["sample_annotation"];
    auto& calib = records_["calibrated_sensor"];
    auto scene_of_sample = [&](Row s) { return s == kNone ? int64_t(-1) : int64_t(sample[size_t(s)].ref[0]); };
    auto sensor_of = [&](Row r) {
      const Row c = sd[size_t(r)].ref[4];
      return c == kNone ? int64_t(-1) : int64_t(calib[size_t(c)].ref[0]);
    };
    check_links(
        "sample", [&](Row r) { return scene_of_sample(r); }, [&](Row r) { return sample[size_t(r)].timestamp; });
    check_links(
        "sample_data", [&](Row r) { return sensor_of(r) * 1000003 + scene_of_sample(sd[size_t(r)].ref[0]); },
        [&](Row r) { return sd[size_t(r)].timestamp; });
    check_links(
        "sample_annotation", [&](Row r) { return int64_t(ann[size_t(r)].ref[3]); }, nullptr);

    for (Row s = 0; s < Row(records_["scene"].size()); ++s) {
      const Record& sc = records_["scene"][size_t(s)];
      const std::string owner = where("scene", s);
      if (sc.ref[1] == kNone) continue;
      if (sample[size_t(sc.ref[1])].ref[1] != kNone) problem(owner + ": first_sample_token has a prev");
      const std::vector<Row> chain = walk("sample", sc.ref[1], owner);
      if (!chain.empty() && chain.back() != sc.ref[2]) problem(owner + ": last_sample_token is not the end of the sample chain");
      if (int64_t(chain.size()) != sc.count)
        problem(owner + ": nbr_samples = " + std::to_string(sc.count) + " but the chain has " + std::to_string(chain.size()) + " samples");
    }
    for (Row i = 0; i < Row(records_["instance"].size()); ++i) {
      const Record& in = records_["instance"][size_t(i)];
      if (in.ref[1] == kNone) continue;
      const std::string owner = where("instance", i);
      const std::vector<Row> chain = walk("sample_annotation", in.ref[1], owner);
      if (!chain.empty() && chain.back() != in.ref[2]) problem(owner + ": last_annotation_token is not the end of the annotation chain");
      if (int64_t(chain.size()) != in.count)
        problem(owner + ": nbr_annotations = " + std::to_string(in.count) + " but the chain has " + std::to_string(chain.size()));
      for (Row a : chain)
        if (ann[size_t(a)].ref[3] != i) problem(owner + ": its annotation chain runs into another instance");
    }
    // Every sample has a LIDAR_TOP keyframe.
    std::vector<int> lidar_keys(sample.size(), 0);
    const auto& sensors = records_["sensor"];
    for (Row r = 0; r < Row(sd.size()); ++r) {
      const int64_t sensor = sensor_of(r);
      if (sd[size_t(r)].flag && sensor >= 0 && sensors[size_t(sensor)].text2 == "LIDAR_TOP" && sd[size_t(r)].ref[0] != kNone)
        ++lidar_keys[size_t(sd[size_t(r)].ref[0])];
    }
    for (Row s = 0; s < Row(sample.size()); ++s)
      if (lidar_keys[size_t(s)] != 1)
        problem(where("sample", s) + ": has " + std::to_string(lidar_keys[size_t(s)]) + " LIDAR_TOP keyframes (expected 1)");
    // Logs in maps, map files present.
    if (usable("log") && usable("map")) {
      std::vector<bool> mapped(records_["log"].size(), false);
      for (Row m = 0; m < Row(records_["map"].size()); ++m) {
        const Record& mp = records_["map"][size_t(m)];
        for (Row l : mp.list)
          if (l != kNone) mapped[size_t(l)] = true;
        if (!mp.text.empty() && !fs::exists(root_ + "/" + mp.text))
          problem(where("map", m) + ": map file missing: " + root_ + "/" + mp.text);
      }
      for (Row l = 0; l < Row(mapped.size()); ++l)
        if (!mapped[size_t(l)]) problem(where("log", l) + ": is in no map's log_tokens (the devkit needs every log in a map)");
    }
  }

  void check_lidar_files() {
    if (!usable("sample_data") || !usable("calibrated_sensor") || !usable("sensor")) return;
    const auto& sd = records_["sample_data"];
    const auto& calib = records_["calibrated_sensor"];
    const auto& sensors = records_["sensor"];
    std::vector<float> buffer;
    for (Row r = 0; r < Row(sd.size()); ++r) {
      const Row c = sd[size_t(r)].ref[4];
      if (c == kNone || calib[size_t(c)].ref[0] == kNone || sensors[size_t(calib[size_t(c)].ref[0])].text != "lidar") continue;
      ++report_.lidar_files;
      const std::string file = root_ + "/" + sd[size_t(r)].text;
      std::error_code ec;
      const auto bytes = fs::file_size(file, ec);
      if (ec) {
        problem(where("sample_data", r) + ": LiDAR file missing: " + file);
        continue;
      }
      if (bytes % 20 != 0) {
        problem(where("sample_data", r) + ": LiDAR file " + file + " has " + std::to_string(bytes) +
                " bytes, not a multiple of 20 (truncated?)");
        continue;
      }
      buffer.resize(bytes / 4);
      std::ifstream in(file, std::ios::binary);
      in.read(reinterpret_cast<char*>(buffer.data()), std::streamsize(bytes));
      if (!in || in.gcount() != std::streamsize(bytes)) {
        problem(where("sample_data", r) + ": reading LiDAR file " + file + " failed after " + std::to_string(in.gcount()) + " bytes");
        continue;
      }
      for (size_t i = 0; i < buffer.size(); ++i)
        if (!std::isfinite(buffer[i])) {
          problem(where("sample_data", r) + ": LiDAR file " + file + " has a non-finite value at point " + std::to_string(i / 5));
          break;
        }
    }
  }

  std::string root_, folder_;
  CheckOptions options_;
  CheckReport report_;
  std::unordered_map<std::string, bool> usable_;
  std::unordered_map<std::string, std::unordered_map<std::string, Row>> tokens_;
  std::unordered_map<std::string, std::vector<const std::string*>> token_of_;  // row -> token (keys of tokens_)
  std::unordered_map<std::string, std::vector<Record>> records_;
};

}  // namespace

CheckReport check_dataset(const std::string& dataroot, const std::string& version, const CheckOptions& options) {
  return Checker(dataroot, version, options).run();
}

}  // namespace pnp
