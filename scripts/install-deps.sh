#!/usr/bin/env bash
# Installs every Debian 12 package posevote needs. Idempotent: packages already
# installed are skipped, and nothing is downloaded when all are present.
# Usage: scripts/install-deps.sh   (as root, or with sudo available)
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev libopencv-dev libpcl-dev libceres-dev libyaml-cpp-dev
  libbenchmark-dev libgtest-dev libgmock-dev libtorch-dev libnanoflann-dev libcli11-dev
  # Gloo headers: torch's c10d ProcessGroupGloo.hpp includes <gloo/...> (docs/scale-out.md).
  libgloo-dev
  libspdlog-dev nlohmann-json3-dev libtbb-dev zlib1g-dev
  # OpenBLAS: torch's sgemm must not bind to ATLAS (pulled in by Ceres); see docs/blas.md.
  libopenblas0-pthread libopenblas-dev
  # Plotting for the PNG charts (vote-bench, training curves).
  gnuplot-nox
  # Real PyTorch writes the checkpoint files the torch.save reader is tested on
  # (tests/torch_file/make_torch_files.py, run by ctest).
  python3-torch python3-numpy
  # The posevote Python package (python/, docs/python.md) and its tests.
  python3-dev pybind11-dev python3-pytest
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${#missing[@]} packages: ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
echo "install-deps: done"
