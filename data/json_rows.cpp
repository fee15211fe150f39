// The streaming table reader; see json_rows.h.
#include "data/json_rows.h"

#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

#include "autograd/error.h"

namespace pnp {

const JsonField* JsonRow::find(std::string_view key) const {
  for (size_t i = 0; i < used; ++i)
    if (fields[i].key == key) return &fields[i];
  return nullptr;
}

std::string JsonRow::where() const {
  std::string out = detail::concat(*file_, " row ", index_);
  const JsonField* token = find("token");
  if (token && token->kind == JsonField::Kind::String) out += " (token " + token->text + ")";
  return out;
}

const JsonField& JsonRow::require(std::string_view key) const {
  const JsonField* f = find(key);
  PNP_CHECK(f, where(), ": missing field '", key, "'");
  return *f;
}

static const char* kind_name(JsonField::Kind kind) {
  switch (kind) {
    case JsonField::Kind::Null:
      return "null";
    case JsonField::Kind::Bool:
      return "a boolean";
    case JsonField::Kind::Integer:
      return "an integer";
    case JsonField::Kind::Float:
      return "a float";
    case JsonField::Kind::String:
      return "a string";
    case JsonField::Kind::Numbers:
      return "a list of numbers";
    case JsonField::Kind::Strings:
      return "a list of strings";
  }
  return "?";
}

const std::string& JsonRow::string(std::string_view key) const {
  const JsonField& f = require(key);
  PNP_CHECK(f.kind == JsonField::Kind::String, where(), ": field '", key, "' is ", kind_name(f.kind), ", expected a string");
  return f.text;
}

int64_t JsonRow::integer(std::string_view key) const {
  const JsonField& f = require(key);
  PNP_CHECK(f.kind == JsonField::Kind::Integer, where(), ": field '", key, "' is ", kind_name(f.kind), ", expected an integer");
  return f.integer;
}

double JsonRow::number(std::string_view key) const {
  const JsonField& f = require(key);
  if (f.kind == JsonField::Kind::Integer) return double(f.integer);
  PNP_CHECK(f.kind == JsonField::Kind::Float, where(), ": field '", key, "' is ", kind_name(f.kind), ", expected a number");
  return f.number;
}

bool JsonRow::boolean(std::string_view key) const {
  const JsonField& f = require(key);
  PNP_CHECK(f.kind == JsonField::Kind::Bool, where(), ": field '", key, "' is ", kind_name(f.kind), ", expected true or false");
  return f.boolean;
}

const std::vector<double>& JsonRow::numbers(std::string_view key, int64_t expected) const {
  const JsonField& f = require(key);
  static const std::vector<double> empty;
  // An empty list is parsed as Strings (no element told its type); it is also an empty number list.
  if (f.kind == JsonField::Kind::Strings && f.strings.empty()) {
    PNP_CHECK(expected <= 0, where(), ": field '", key, "' is an empty list, expected ", expected, " numbers");
    return empty;
  }
  PNP_CHECK(f.kind == JsonField::Kind::Numbers, where(), ": field '", key, "' is ", kind_name(f.kind), ", expected a list of numbers");
  PNP_CHECK(expected < 0 || int64_t(f.numbers.size()) == expected, where(), ": field '", key, "' has ", f.numbers.size(),
            " numbers, expected ", expected);
  return f.numbers;
}

const std::vector<std::string>& JsonRow::strings(std::string_view key) const {
  const JsonField& f = require(key);
  static const std::vector<std::string> empty;
  if (f.kind == JsonField::Kind::Numbers && f.numbers.empty()) return empty;
  PNP_CHECK(f.kind == JsonField::Kind::Strings, where(), ": field '", key, "' is ", kind_name(f.kind), ", expected a list of strings");
  return f.strings;
}

namespace {

using json = nlohmann::json;

// SAX handler: depth 1 = the top-level list, 2 = a row object, >= 3 = inside a field's list.
class RowHandler : public nlohmann::json_sax<json> {
 public:
  RowHandler(const std::string& file, const std::function<void(const JsonRow&)>& on_row) : on_row_(on_row) { row_.file_ = &file; }

  bool null() override {
    return scalar([](JsonField& f) { f.kind = JsonField::Kind::Null; });
  }
  bool boolean(bool v) override {
    return scalar([v](JsonField& f) {
      f.kind = JsonField::Kind::Bool;
      f.boolean = v;
    });
  }
  bool number_integer(number_integer_t v) override { return integer(v); }
  bool number_unsigned(number_unsigned_t v) override { return integer(int64_t(v)); }
  bool number_float(number_float_t v, const string_t&) override {
    if (depth_ >= 3) return list_number(v);
    return scalar([v](JsonField& f) {
      f.kind = JsonField::Kind::Float;
      f.number = v;
    });
  }
  bool string(string_t& v) override {
    if (depth_ >= 3) {
      JsonField& f = current();
      if (f.kind == JsonField::Kind::Numbers && !f.numbers.empty()) return fail("a list mixing numbers and strings");
      f.kind = JsonField::Kind::Strings;
      f.strings.push_back(std::move(v));
      return true;
    }
    return scalar([&v](JsonField& f) {
      f.kind = JsonField::Kind::String;
      f.text = std::move(v);
    });
  }
  bool binary(binary_t&) override { return fail("binary data"); }
  bool start_object(std::size_t) override {
    if (depth_ != 1) return fail(depth_ == 0 ? "an object at the top level (a table is a list of objects)" : "a nested object");
    depth_ = 2;
    row_.used = 0;
    return true;
  }
  bool key(string_t& k) override {
    if (row_.used == row_.fields.size()) row_.fields.emplace_back();
    JsonField& f = row_.fields[row_.used++];
    f.key = std::move(k);
    f.kind = JsonField::Kind::Null;
    f.numbers.clear();
    f.strings.clear();
    return true;
  }
  bool end_object() override {
    depth_ = 1;
    on_row_(row_);
    ++row_.index_;
    return true;
  }
  bool start_array(std::size_t) override {
    if (depth_ == 0) {
      depth_ = 1;
      return true;
    }
    if (depth_ == 1) return fail("a list inside the top-level list (rows must be objects)");
    if (depth_ == 2) {
      JsonField& f = current();
      f.kind = JsonField::Kind::Strings;  // until an element says otherwise; [] stays an empty list
    }
    ++depth_;
    return true;
  }
  bool end_array() override {
    if (depth_ == 1) {
      depth_ = 0;
      return true;
    }
    --depth_;
    return true;
  }
  bool parse_error(std::size_t position, const std::string& last_token, const nlohmann::detail::exception& ex) override {
    throw Error(detail::concat(*row_.file_, ": malformed JSON at byte ", position, " (near '", last_token.substr(0, 40), "'): ", ex.what(),
                               ". The file is truncated or corrupt; restore it from the dataset archive."));
  }

 private:
  template <class Set>
  bool scalar(Set set) {
    if (depth_ != 2) return fail(depth_ >= 3 ? "a non-number, non-string inside a list" : "a value outside a row object");
    set(current());
    return true;
  }
  bool integer(int64_t v) {
    if (depth_ >= 3) return list_number(double(v));
    return scalar([v](JsonField& f) {
      f.kind = JsonField::Kind::Integer;
      f.integer = v;
    });
  }
  bool list_number(double v) {
    JsonField& f = current();
    if (f.kind == JsonField::Kind::Strings && !f.strings.empty()) return fail("a list mixing numbers and strings");
    f.kind = JsonField::Kind::Numbers;
    f.numbers.push_back(v);
    return true;
  }
  JsonField& current() { return row_.fields[row_.used - 1]; }
  bool fail(const char* what) {
    throw Error(
        detail::concat(*row_.file_, " row ", row_.index_, ": unexpected ", what, "; a nuScenes table is a JSON list of flat objects"));
  }

  const std::function<void(const JsonRow&)>& on_row_;
  JsonRow row_;
  int depth_ = 0;
};

}  // namespace

void read_json_rows(const std::string& path, const std::function<void(const JsonRow&)>& on_row) {
  // An istream, not a FILE*: nlohmann reads a FILE* with getc, which takes the stream's lock for
  // every byte once the process has a second thread (60% of the load time of trainval-sized
  // tables); std::streambuf hands out bytes from its buffer without locking.
  std::vector<char> buffer(size_t(1) << 20);
  std::ifstream file;
  file.rdbuf()->pubsetbuf(buffer.data(), std::streamsize(buffer.size()));
  file.open(path, std::ios::binary);
  PNP_CHECK(file, "cannot open ", path, " (missing table? a nuScenes VERSION folder holds all 13 tables)");
  RowHandler handler(path, on_row);
  const bool ok = json::sax_parse(file, &handler);
  PNP_CHECK(ok, path, ": JSON parsing stopped early");
}

}  // namespace pnp
