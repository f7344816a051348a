#!/bin/bash
# Runs the work-precision study (tests/bench/work_precision.cpp) and writes its CSV, a
# Markdown table and PNG plots into tests/bench/results/. About 5 minutes on one core.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
[ -x "$root/build/tests/dragsim_work_precision" ] || "$root/tools/setup.sh"
out="$here/results/work_precision_$(date +%Y-%m-%d)"
"$root/build/tests/dragsim_work_precision" all > "$out.csv"
/usr/bin/python3 "$here/plot_work_precision.py" "$out.csv" "$out"
