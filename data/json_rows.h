// Streaming reader for nuScenes tables: a JSON file holding one list of flat objects. Rows are
// parsed with nlohmann-json's SAX interface straight into a reusable JsonRow and handed to a
// callback, so a 1 GB table never exists as a JSON document in memory (trainval's
// sample_data.json has 2.6 M rows). Nested numeric lists (camera_intrinsic) are flattened.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace pnp {

struct JsonField {
  enum class Kind { Null, Bool, Integer, Float, String, Numbers, Strings };
  std::string key;
  Kind kind = Kind::Null;
  bool boolean = false;
  int64_t integer = 0;
  double number = 0;
  std::string text;
  std::vector<double> numbers;
  std::vector<std::string> strings;
};

// One object of the list. Accessors throw pnp::Error naming the file, the row and its token,
// the field and what was expected.
class JsonRow {
 public:
  const std::string& file() const { return *file_; }
  int64_t index() const { return index_; }
  const JsonField* find(std::string_view key) const;

  const std::string& string(std::string_view key) const;
  int64_t integer(std::string_view key) const;
  double number(std::string_view key) const;  // integer or float
  bool boolean(std::string_view key) const;
  // A list of numbers (nested lists flattened); `expected` >= 0 checks the count.
  const std::vector<double>& numbers(std::string_view key, int64_t expected = -1) const;
  const std::vector<std::string>& strings(std::string_view key) const;  // [] is accepted
  // "file row N (token T)" for messages.
  std::string where() const;

  // Used by the parser.
  std::vector<JsonField> fields;
  size_t used = 0;
  const std::string* file_ = nullptr;
  int64_t index_ = 0;

 private:
  const JsonField& require(std::string_view key) const;
};

// Parses `path` (a JSON list of objects) and calls on_row for each object, in file order.
// Throws pnp::Error naming the file and byte offset when the JSON is malformed, when the top
// level is not a list of objects, or when the file cannot be opened.
void read_json_rows(const std::string& path, const std::function<void(const JsonRow&)>& on_row);

}  // namespace pnp
