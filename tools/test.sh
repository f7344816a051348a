#!/bin/bash
# Installs what is missing, builds, and runs every test with ctest.
# Usage: tools/test.sh [--slow]   (--slow adds the full-box suites, label "slow")
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
"$here/tools/setup.sh" "$here/build"
cd "$here/build"
jobs=$(nproc 2>/dev/null || echo 2)
if [ "${1:-}" = "--slow" ]; then
  ctest --output-on-failure -j"$jobs"
else
  ctest --output-on-failure -j"$jobs" -LE slow
fi
# P4 across compilers: a clang++ build must give the g++ build's digests on the CI scenes.
# tools/setup.sh installs clang-14, so a missing clang is a broken setup, not a skip.
command -v clang++-14 >/dev/null || { echo "FAIL: clang++-14 not found (tools/setup.sh installs clang-14)"; exit 1; }
CC=clang-14 CXX=clang++-14 cmake -S "$here" -B "$here/build-clang" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF >/dev/null
cmake --build "$here/build-clang" -j"$jobs" --target dragsim >/dev/null
"$here/tests/compare_compilers.sh" "$here/build/dragsim" "$here/build-clang/dragsim"
