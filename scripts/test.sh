#!/usr/bin/env bash
# Sets up, builds and runs the whole test suite: the README's test command (and CI's, via .ci/run).
# Usage: scripts/test.sh [BUILD_DIR] [extra cmake args...]
#   1. BUILD_DIR (default build/): the Release tree as scripts/build.sh makes it (extra cmake args
#      go here), then its ctest.
#   2. BUILD_DIR-asan/: the torch-free code and its tests under ASan + UBSan
#      (-DPOSEVOTE_SANITIZE=ON, -O1 -g1; no LibTorch, benchmarks or fuzz targets), then its ctest.
#      POSEVOTE_TEST_SANITIZE=0 skips this tree.
# Prints the seconds each step took (docs/reliability.md, "CI cost").
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${1:-build}
asan_dir=${build_dir%/}-asan
sanitize=${POSEVOTE_TEST_SANITIZE:-1}

times=()
step() {  # step NAME COMMAND...: runs COMMAND, records its seconds under NAME
  local name=$1 start
  shift
  start=$(date +%s)
  "$@"
  times+=("$name $(( $(date +%s) - start )) s")
}

step install scripts/install-deps.sh
step release-build scripts/build.sh "$@"
step release-ctest ctest --test-dir "$build_dir" --output-on-failure --parallel "$(nproc)"
if [ "$sanitize" != 0 ]; then
  step asan-build scripts/build.sh "$asan_dir" -DPOSEVOTE_SANITIZE=ON -DPOSEVOTE_WITH_TORCH=OFF \
    -DPOSEVOTE_BUILD_BENCHMARKS=OFF -DPOSEVOTE_FUZZ=OFF
  # UBSan's reports carry a stack trace in the CI log; every report fails its test either way
  # (-fno-sanitize-recover, ASan's default abort).
  step asan-ctest env UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1}" \
    ctest --test-dir "$asan_dir" --output-on-failure --parallel "$(nproc)"
fi
printf 'test.sh: %s\n' "${times[@]}"
