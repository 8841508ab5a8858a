#!/usr/bin/env bash
# Sets up, builds and runs the main job: `posevote demo`. The README's first command.
# Builds only what the demo needs (the posevote executable and the plugin libraries), not the
# tests and benchmarks that scripts/test.sh builds as well: the same build/ tree, so a later
# scripts/test.sh reuses everything compiled here.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
build_dir=build
generator=()
if command -v ninja >/dev/null 2>&1; then generator=(-G Ninja); fi
if [ ! -f "$build_dir/CMakeCache.txt" ]; then
  cmake -S . -B "$build_dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release
fi
cmake --build "$build_dir" --parallel "$(nproc)" --target posevote_demo_targets
"$build_dir/bin/posevote" demo "$@"
