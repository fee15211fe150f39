#!/usr/bin/env bash
# The test command: set-up, configure, build, run every test. Exits non-zero on any failure.
#   scripts/test.sh               Release build in build/, the whole suite
#   scripts/test.sh --sanitize    the same under AddressSanitizer + UBSan, in build-asan/
#   extra arguments go to ctest, e.g. scripts/test.sh -L gradcheck
set -euo pipefail
cd "$(dirname "$0")/.."

build_dir=build
cmake_args=(-DCMAKE_BUILD_TYPE=Release -DPNP_WERROR=ON)
if [[ "${1:-}" == "--sanitize" ]]; then
  shift
  build_dir=build-asan
  cmake_args=(-DCMAKE_BUILD_TYPE=RelWithDebInfo -DPNP_WERROR=ON "-DPNP_SANITIZE=address;undefined"
              -DPNP_BUILD_BENCH=OFF)
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
  export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
fi

bash scripts/setup.sh
jobs=$(nproc)
cmake -S . -B "$build_dir" "${cmake_args[@]}" >/dev/null
cmake --build "$build_dir" -j "$jobs"
ctest --test-dir "$build_dir" --output-on-failure -j "$jobs" "$@"
