#!/usr/bin/env bash
# Sets up, builds and runs the main job: `posevote demo`. The README's first command.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh build
build/bin/posevote demo "$@"
