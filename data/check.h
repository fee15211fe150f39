// A whole-dataset check, the way a file-system check works: read everything, trust nothing,
// list every problem found (the official devkit loads many broken datasets silently). Checks:
// every table exists and parses; every field a row needs is there with its type; every token is
// unique and every reference resolves; prev/next chains are mutual, stay in one scene / sensor /
// instance and have increasing timestamps; scene and instance first/last tokens and counts agree
// with their chains; every keyframe sample has a LIDAR_TOP keyframe; every log is in a map and
// every map file exists; every LiDAR file exists, has a size that is a multiple of 20 and finite
// values.
#pragma once

#include <string>
#include <vector>

namespace pnp {

struct CheckOptions {
  bool check_files = true;     // read every LiDAR file (the slow part)
  size_t max_problems = 1000;  // stop listing after this many
};

struct CheckReport {
  std::vector<std::string> problems;
  int64_t rows = 0, lidar_files = 0;
  bool ok() const { return problems.empty(); }
};

CheckReport check_dataset(const std::string& dataroot, const std::string& version, const CheckOptions& options = {});

}  // namespace pnp
