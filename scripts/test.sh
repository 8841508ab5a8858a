#!/usr/bin/env bash
# Sets up, builds and runs the whole test suite: the README's test command.
# Usage: scripts/test.sh [BUILD_DIR] [extra cmake args...]
set -euo pipefail
cd "$(dirname "$0")/.."
build_dir=${1:-build}
scripts/install-deps.sh
scripts/build.sh "$@"
ctest --test-dir "$build_dir" --output-on-failure --parallel "$(nproc)"
