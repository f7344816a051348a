#!/bin/bash
# Installs dragsim's build and plot dependencies from Debian's archive, idempotently:
# apt-get update runs only when a package is missing. Then configures and builds. python3-scipy
# is listed itself (not left to a Recommends): tests/test_drag_fit.cpp fails without it, as
# tests/test_digest_python.cpp does without python3-xxhash (libxxhash-dev: the digests). The
# Python module (python/) needs python3-dev and pybind11-dev; its tests read trajectories with
# python3-gsd and python3-mdanalysis, and `dragsim movie` encodes with ffmpeg.
# Usage: tools/setup.sh [build-dir]   (default: build)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$here/build}
packages=(build-essential cmake pkg-config libeigen3-dev libhdf5-dev hdf5-tools capnproto libcapnp-dev
          libzstd-dev libgtest-dev libcli11-dev libtomlplusplus-dev nlohmann-json3-dev
          libxxhash-dev python3-numpy python3-scipy python3-matplotlib python3-h5py python3-xxhash clang-14
          libomp-14-dev slurm-wlm munge python3-dev pybind11-dev python3-pybind11 python3-gsd python3-mdanalysis
          ffmpeg)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >/dev/null
fi
jobs=$(nproc 2>/dev/null || echo 2)
cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j"$jobs"
