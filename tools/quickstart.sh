#!/bin/bash
# Installs, builds, runs the demo drag scene (scenarios/demo.toml, under a minute) and
# prints the measured V and drag beside the perfect-fluid prediction.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
"$here/tools/setup.sh" "$here/build"
out=${1:-$here/out/demo}
"$here/build/dragsim" run "$here/scenarios/demo.toml" --out "$out" --force
echo
echo "results: $out/summary.json, $out/tracer.csv (resolved scenario: $out/scenario.toml)"
