// The build's facts (train/build_info.h); the compile definitions come from train/CMakeLists.txt.
#include "train/build_info.h"

namespace pnp {

nlohmann::ordered_json build_info_json() {
  nlohmann::ordered_json j;
  j["version"] = PNP_VERSION;
  j["commit"] = build_commit();
  j["dirty"] = build_dirty();
  j["diff_sha256"] = build_diff_sha256();
  j["build_type"] = PNP_BUILD_TYPE;
  j["compiler"] = PNP_COMPILER;
  j["native"] = bool(PNP_BUILD_NATIVE);
  j["mpi"] = bool(PNP_BUILD_MPI);
  j["sanitize"] = PNP_BUILD_SANITIZE;
  return j;
}

std::string build_info_line(const std::string& tool) {
  const std::string commit = build_commit();
  std::string line = tool + " " + PNP_VERSION + ", commit " + (commit.size() > 12 ? commit.substr(0, 12) : commit);
  if (build_dirty()) line += " (with uncommitted changes)";
  line += std::string(", ") + PNP_BUILD_TYPE + ", " + PNP_COMPILER;
  line += PNP_BUILD_NATIVE ? ", -march=native" : ", portable (kernels dispatch at run time)";
  line += PNP_BUILD_MPI ? ", MPI on" : ", MPI off";
  if (std::string(PNP_BUILD_SANITIZE).size()) line += std::string(", sanitizers ") + PNP_BUILD_SANITIZE;
  return line;
}

}  // namespace pnp
