// Split lookup; see splits.h.
#include "data/splits.h"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "autograd/error.h"

#ifndef PNP_SOURCE_DIR
#error "PNP_SOURCE_DIR must be defined by the build"
#endif

namespace pnp {

namespace {

nlohmann::json read_json(const std::string& path) {
  std::ifstream in(path);
  PNP_CHECK(in, "cannot open ", path);
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw Error(detail::concat(path, ": malformed JSON at byte ", e.byte, ": ", e.what()));
  }
}

// The lists of one file: {"name": ["scene-0001", ...], ...}; keys starting with '_' are comments.
std::vector<std::pair<std::string, std::vector<std::string>>> read_splits(const std::string& path) {
  const nlohmann::json j = read_json(path);
  PNP_CHECK(j.is_object(), path, ": expected an object {\"split name\": [scene names]}");
  std::vector<std::pair<std::string, std::vector<std::string>>> out;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!it.key().empty() && it.key()[0] == '_') continue;
    PNP_CHECK(it.value().is_array(), path, ": split '", it.key(), "' must be a list of scene names");
    std::vector<std::string> names;
    for (const auto& v : it.value()) {
      PNP_CHECK(v.is_string(), path, ": split '", it.key(), "' holds a non-string entry");
      names.push_back(v.get<std::string>());
    }
    out.emplace_back(it.key(), std::move(names));
  }
  return out;
}

std::vector<std::pair<std::string, std::vector<std::string>>> all_splits(const NuScenes& ns) {
  std::vector<std::pair<std::string, std::vector<std::string>>> out;
  const std::string own = ns.dataroot() + "/" + ns.version() + "/splits.json";
  if (std::filesystem::exists(own)) out = read_splits(own);
  const std::string official = official_splits_file();
  PNP_CHECK(std::filesystem::exists(official), "the official nuScenes split lists are missing: ", official,
            " (they ship in configs/splits/; set PNP_SPLITS_FILE to their path)");
  for (auto& [name, scenes] : read_splits(official)) {
    PNP_CHECK(std::none_of(out.begin(), out.end(), [&](const auto& s) { return s.first == name; }), own, ": split '", name,
              "' has the name of an official split; a dataset's own splits need other names (e.g. synth_train), as in the devkit");
    out.emplace_back(name, std::move(scenes));
  }
  return out;
}

}  // namespace

std::string official_splits_file() {
  if (const char* env = std::getenv("PNP_SPLITS_FILE")) return env;
  return std::string(PNP_SOURCE_DIR) + "/configs/splits/nuscenes.json";
}

std::vector<std::string> split_names(const NuScenes& ns) {
  std::vector<std::string> names;
  for (const auto& s : all_splits(ns)) names.push_back(s.first);
  return names;
}

std::vector<Row> split_scenes(const NuScenes& ns, const std::string& split) {
  const auto splits = all_splits(ns);
  auto it = std::find_if(splits.begin(), splits.end(), [&](const auto& s) { return s.first == split; });
  if (it == splits.end()) {
    std::string known;
    for (const auto& s : splits) known += (known.empty() ? "" : ", ") + s.first;
    throw Error(detail::concat("unknown split '", split, "' for ", ns.dataroot(), "/", ns.version(), " (known: ", known,
                               "; a dataset's own splits go in VERSION/splits.json)"));
  }
  std::set<Row> rows;
  for (const std::string& name : it->second) {
    const Row r = ns.find_scene(name);
    if (r != kNone) rows.insert(r);
  }
  PNP_CHECK(!rows.empty(), "split '", split, "' names ", it->second.size(), " scenes, none of which is in ", ns.dataroot(), "/",
            ns.version());
  return {rows.begin(), rows.end()};
}

}  // namespace pnp
