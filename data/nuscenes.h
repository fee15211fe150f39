// The nuScenes tables of one DATAROOT/VERSION, parsed into compact structs. All 13 tables are
// read (../shared/docs/nuscenes.md); every token a row refers to is resolved to a row index of
// the table it names (-1 where the field is "", as prev/next at the ends of a chain), so the
// rest of the code never handles token strings. A token that refers to nothing, a duplicate
// token, a missing table or malformed JSON stops loading with a message naming the file, row,
// field and token. Tables are parsed in parallel (one thread a table), references resolved
// once all are read: trainval-sized metadata loads in about half a minute and 1.3 GB.
#pragma once

#include <array>
#include <compare>
#include <cstdint>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace pnp {

using Row = int32_t;  // row index into a table; -1 = none
constexpr Row kNone = -1;

struct Pose {
  std::array<double, 3> translation{};
  std::array<double, 4> rotation{1, 0, 0, 0};  // unit quaternion [w, x, y, z]
};

struct SceneRow {
  std::string name, description;
  Row log = kNone;
  int32_t nbr_samples = 0;
  Row first_sample = kNone, last_sample = kNone;
};
struct SampleRow {
  int64_t timestamp = 0;
  Row scene = kNone, prev = kNone, next = kNone;
};
struct SampleDataRow {  // 2.6 M rows in trainval: kept small; filename and fileformat live in NuScenes
  Row sample = kNone, ego_pose = kNone, calibrated_sensor = kNone, prev = kNone, next = kNone;
  int32_t width = 0, height = 0;
  int64_t timestamp = 0;
  uint64_t filename_offset = 0;  // into NuScenes' filename arena
  uint32_t filename_length = 0;
  uint8_t fileformat = 0;  // index into NuScenes' fileformat names
  bool is_key_frame = false;
};
struct SampleAnnotationRow {
  Row sample = kNone, instance = kNone, visibility = kNone, prev = kNone, next = kNone;
  std::array<Row, 2> attributes{kNone, kNone};  // nuScenes boxes carry at most one; two kept
  int32_t attribute_count = 0;
  std::array<double, 3> translation{}, size{};  // size = [w, l, h]
  std::array<double, 4> rotation{1, 0, 0, 0};
  int32_t num_lidar_pts = 0, num_radar_pts = 0;
};
struct EgoPoseRow {
  Pose pose;
  int64_t timestamp = 0;
};
struct CalibratedSensorRow {
  Row sensor = kNone;
  Pose pose;
  std::vector<double> camera_intrinsic;
};
struct SensorRow {
  std::string channel, modality;
};
struct InstanceRow {
  Row category = kNone;
  int32_t nbr_annotations = 0;
  Row first_annotation = kNone, last_annotation = kNone;
};
struct CategoryRow {
  std::string name, description;
};
struct AttributeRow {
  std::string name, description;
};
struct VisibilityRow {
  std::string level, description;
};
struct LogRow {
  std::string logfile, vehicle, date_captured, location;
};
struct MapRow {
  std::vector<Row> logs;
  std::string category, filename;
};

// The tokens of one table, in row order, with a lookup from token to row. nuScenes tokens are 32
// lowercase hex digits; those are kept as 128-bit keys in an open-addressing index (24 bytes a row instead
// of ~130 for a string in a hash map; trainval has 7.5 M tokens). Any other token works too.
struct TokenKey {
  uint64_t hi = 0, lo = 0;
  auto operator<=>(const TokenKey&) const = default;
};

class TokenColumn {
 public:
  Row size() const { return Row(hex_.size()); }
  std::string token(Row row) const;
  Row find(std::string_view token) const;  // kNone when absent (valid once finalised)
  void add(std::string_view token);        // appends a row
  // Builds the index; returns "" or a message naming a duplicate token and its rows.
  std::string finalize();
  // Parses a 32-lowercase-hex token; false for any other string.
  static bool parse_hex(std::string_view token, TokenKey& key);
  static std::string hex_string(const TokenKey& key);
  Row find_key(const TokenKey& key) const;  // the row of a hex token, kNone when absent

 private:
  std::vector<TokenKey> hex_;                   // per row (unused for plain rows)
  std::vector<Row> slots_;                      // open-addressing hash of the hex rows (power-of-two size)
  std::unordered_map<std::string, Row> plain_;  // tokens that are not 32 lowercase hex digits
  std::unordered_map<Row, std::string> plain_token_;
  std::string duplicate_;
};

struct NuScenesTables {
  std::vector<SceneRow> scene;
  std::vector<SampleRow> sample;
  std::vector<SampleDataRow> sample_data;
  std::vector<SampleAnnotationRow> sample_annotation;
  std::vector<EgoPoseRow> ego_pose;
  std::vector<CalibratedSensorRow> calibrated_sensor;
  std::vector<SensorRow> sensor;
  std::vector<InstanceRow> instance;
  std::vector<CategoryRow> category;
  std::vector<AttributeRow> attribute;
  std::vector<VisibilityRow> visibility;
  std::vector<LogRow> log;
  std::vector<MapRow> map;
};

// The 13 table names in load order.
const std::vector<std::string>& nuscenes_table_names();

class NuScenes {
 public:
  // Reads DATAROOT/VERSION/*.json. Throws pnp::Error on a missing table, malformed JSON, a
  // missing or mistyped field, a duplicate token, or a token that refers to nothing.
  NuScenes(std::string dataroot, std::string version);

  const std::string& dataroot() const { return dataroot_; }
  const std::string& version() const { return version_; }
  const NuScenesTables& tables() const { return tables_; }
  // The token of a row: token("sample_data", 17).
  std::string token(std::string_view table, Row row) const;
  // The row of a token in a table, kNone when absent.
  Row find(std::string_view table, std::string_view token) const;
  Row find_scene(std::string_view name) const;  // kNone when absent

  // Per sample: its sample_data rows that are keyframes, and its annotations.
  const std::vector<Row>& sample_keyframes(Row sample) const { return sample_keyframes_[size_t(sample)]; }
  const std::vector<Row>& sample_annotations(Row sample) const { return sample_annotations_[size_t(sample)]; }
  // The channel of a sample_data row ("LIDAR_TOP", "CAM_FRONT", ...).
  const std::string& channel(Row sample_data) const;
  // The keyframe sample_data of `channel` for a sample, kNone when the sample has none.
  Row keyframe_of(Row sample, std::string_view channel) const;
  // The samples of a scene in time order (first_sample_token through next).
  std::vector<Row> scene_samples(Row scene) const;
  std::string_view filename(Row sample_data) const;      // relative to the dataroot, e.g. samples/LIDAR_TOP/x.pcd.bin
  const std::string& fileformat(Row sample_data) const;  // "pcd", "jpg"
  std::string path_of(Row sample_data) const { return dataroot_ + "/" + std::string(filename(sample_data)); }

 private:
  const TokenColumn& column(std::string_view table) const;

  std::string dataroot_, version_;
  NuScenesTables tables_;
  std::unordered_map<std::string, TokenColumn> tokens_;  // table name -> tokens
  std::string filenames_;                                // every sample_data filename, back to back
  std::vector<std::string> fileformats_;
  std::vector<std::vector<Row>> sample_keyframes_, sample_annotations_;
  std::unordered_map<std::string, Row> scene_by_name_;
};

}  // namespace pnp
