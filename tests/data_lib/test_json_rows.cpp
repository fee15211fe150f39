// The streaming table reader: fields and types, nested lists, and malformed input reported with
// the file, row, field and byte offset.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "autograd/error.h"
#include "data/json_rows.h"

using namespace pnp;
namespace fs = std::filesystem;

namespace {

std::string write_temp(const std::string& name, const std::string& text) {
  const fs::path path = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()) + ".json");
  std::ofstream(path) << text;
  return path.string();
}

std::string error_of(
    const std::string& path, const std::function<void(const JsonRow&)>& f = [](const JsonRow&) {}) {
  try {
    read_json_rows(path, f);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(JsonRows, ReadsFieldsOfEveryKind) {
  const std::string path = write_temp("rows_ok",
                                      R"([{"token": "a", "n": 3, "x": 1.5, "b": true, "v": [1, 2.5, 3], "s": ["p", "q"], "e": [],
                                           "m": [[1, 0], [0, 1]], "z": null},
                                          {"token": "b", "n": -7, "x": 2, "b": false, "v": [], "s": [], "e": [], "m": [], "z": null}])");
  std::vector<std::string> tokens;
  read_json_rows(path, [&](const JsonRow& r) {
    tokens.push_back(r.string("token"));
    if (r.index() == 0) {
      EXPECT_EQ(r.integer("n"), 3);
      EXPECT_DOUBLE_EQ(r.number("x"), 1.5);
      EXPECT_TRUE(r.boolean("b"));
      EXPECT_EQ(r.numbers("v", 3), (std::vector<double>{1, 2.5, 3}));
      EXPECT_EQ(r.strings("s"), (std::vector<std::string>{"p", "q"}));
      EXPECT_TRUE(r.strings("e").empty());
      EXPECT_TRUE(r.numbers("e").empty());
      EXPECT_EQ(r.numbers("m", 4), (std::vector<double>{1, 0, 0, 1}));  // nested lists are flattened
    } else {
      EXPECT_EQ(r.integer("n"), -7);
      EXPECT_DOUBLE_EQ(r.number("x"), 2.0);  // an integer is also a number
      EXPECT_TRUE(r.numbers("v").empty());
    }
  });
  EXPECT_EQ(tokens, (std::vector<std::string>{"a", "b"}));
}

TEST(JsonRows, FieldErrorsNameFileRowTokenAndField) {
  const std::string path = write_temp("rows_fields", R"([{"token": "t0", "n": 1}, {"token": "t1", "n": "one", "v": [1, 2]}])");
  auto check_row1 = [&](const std::function<void(const JsonRow&)>& f, const std::string& needle) {
    const std::string e = error_of(path, [&](const JsonRow& r) {
      if (r.index() == 1) f(r);
    });
    EXPECT_NE(e.find(path), std::string::npos) << e;
    EXPECT_NE(e.find("row 1 (token t1)"), std::string::npos) << e;
    EXPECT_NE(e.find(needle), std::string::npos) << e;
  };
  check_row1([](const JsonRow& r) { r.integer("n"); }, "field 'n' is a string, expected an integer");
  check_row1([](const JsonRow& r) { r.string("missing"); }, "missing field 'missing'");
  check_row1([](const JsonRow& r) { r.numbers("v", 3); }, "field 'v' has 2 numbers, expected 3");
}

TEST(JsonRows, MalformedJsonGivesFileAndByteOffset) {
  const std::string text = R"([{"token": "a", "n": 1}, {"token": "b", "n": 2)";  // truncated
  const std::string path = write_temp("rows_truncated", text);
  const std::string e = error_of(path);
  EXPECT_NE(e.find(path), std::string::npos) << e;
  EXPECT_NE(e.find("malformed JSON at byte " + std::to_string(text.size() + 1)), std::string::npos) << e;

  const std::string text2 = R"([{"token": "a", "n": 1}, {"token": "b", "n": 2x}])";
  const std::string e2 = error_of(write_temp("rows_badbyte", text2));
  // nlohmann counts bytes from 1: the offending 'x' is byte find("x}") + 1.
  EXPECT_NE(e2.find("malformed JSON at byte " + std::to_string(text2.find("x}") + 1)), std::string::npos) << e2;
}

TEST(JsonRows, WrongShapesAreErrors) {
  EXPECT_NE(error_of(write_temp("rows_object", R"({"token": "a"})")).find("a table is a list of objects"), std::string::npos);
  EXPECT_NE(error_of(write_temp("rows_nested", R"([{"token": "a", "o": {"x": 1}}])")).find("nested object"), std::string::npos);
  EXPECT_NE(error_of(write_temp("rows_mixed", R"([{"token": "a", "v": [1, "x"]}])")).find("mixing numbers and strings"), std::string::npos);
  EXPECT_NE(error_of("/nonexistent/table.json").find("cannot open /nonexistent/table.json"), std::string::npos);
}
