// What made a binary: the project version, the git commit it was built from (and whether its
// compiled sources differed from it), the build type, the compiler and the options that change numbers or
// speed (-march=native, MPI, sanitizers). The tools stamp every record they write with it
// (pnp_train: RUN_DIR/build.json; pnp_eval: metrics.json's "build"), so a result says which code
// made it and scripts/make_report.py can flag records from other code (Note [Records name their
// code], in scripts/make_report.py). The commit comes from cmake/PnpBuildCommit.cmake at build time.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

namespace pnp {

const char* build_commit();       // 40 hex digits, or "unknown" outside a git checkout
bool build_dirty();               // its compiled sources (autograd/ ... train/, cmake/) differed from the commit when built
const char* build_diff_sha256();  // SHA-256 of that difference (git diff HEAD -- the folders); "" when clean

// {"version", "commit", "dirty", "diff_sha256", "build_type", "compiler", "native", "mpi", "sanitize"}
nlohmann::ordered_json build_info_json();

// One line for --build-info: "pnp_eval 0.1.0, commit 82bc5d572fad (with uncommitted changes), Release, GNU 12.2.0, ..., MPI on"
std::string build_info_line(const std::string& tool);

}  // namespace pnp
