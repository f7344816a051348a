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
