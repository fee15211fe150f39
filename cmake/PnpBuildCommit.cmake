# Script mode (cmake -DSOURCE_DIR=... -DOUTPUT=... [-DGIT=...] -P PnpBuildCommit.cmake), run at every
# build by the pnp_build_commit target: writes OUTPUT, a C++ source with the git commit the build was
# made from, whether its compiled sources (the folders below: scripts/make_report.py's CODE_PATHS)
# differed from it, and the SHA-256 of that difference (`git diff HEAD -- FOLDERS`), so a record
# can say it was made by a work in progress and which (Note [Records name their code]). OUTPUT is
# rewritten only when they change, so a build with nothing new recompiles and relinks nothing.
# Outside a git checkout of SOURCE_DIR (a source tarball, even inside another repository) the
# commit is "unknown"; when git cannot say whether the tree is clean, the build counts as dirty.
if(NOT GIT)
  set(GIT git)
endif()
set(folders autograd layers data pnpnet train cmake CMakeLists.txt)
set(commit "unknown")
set(dirty true)
set(diff_sha256 "")
execute_process(COMMAND "${GIT}" -C "${SOURCE_DIR}" rev-parse --show-toplevel OUTPUT_VARIABLE top OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE top_rc ERROR_QUIET)
if(top_rc EQUAL 0)
  file(REAL_PATH "${top}" top)
  file(REAL_PATH "${SOURCE_DIR}" source)
endif()
if(top_rc EQUAL 0 AND top STREQUAL source)
  execute_process(COMMAND "${GIT}" -C "${SOURCE_DIR}" rev-parse HEAD OUTPUT_VARIABLE commit OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  execute_process(COMMAND "${GIT}" --no-optional-locks -C "${SOURCE_DIR}" status --porcelain --untracked-files=no -- ${folders}
                  OUTPUT_VARIABLE status RESULT_VARIABLE status_rc ERROR_QUIET)
  if(status_rc EQUAL 0 AND status STREQUAL "")
    set(dirty false)
  elseif(status_rc EQUAL 0)
    execute_process(COMMAND "${GIT}" --no-optional-locks -C "${SOURCE_DIR}" diff HEAD -- ${folders} OUTPUT_VARIABLE diff ERROR_QUIET)
    string(SHA256 diff_sha256 "${diff}")
  endif()
endif()
set(text "// Written by cmake/PnpBuildCommit.cmake at build time; do not edit.\n#include \"train/build_info.h\"\n\nnamespace pnp {\nconst char* build_commit() { return \"${commit}\"; }\nbool build_dirty() { return ${dirty}; }\nconst char* build_diff_sha256() { return \"${diff_sha256}\"; }\n}  // namespace pnp\n")
set(old "")
if(EXISTS "${OUTPUT}")
  file(READ "${OUTPUT}" old)
endif()
if(NOT old STREQUAL text)
  file(WRITE "${OUTPUT}" "${text}")
endif()
