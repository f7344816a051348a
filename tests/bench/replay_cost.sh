#!/bin/bash
# What a replayed window costs against the live run of the same steps (issue: at most 1.2x).
# The full MODEL.md scene (scenarios/base.toml, 210 x 105, about 15,000 grains) runs STEPS
# steps live with a checkpoint every CKPT steps (events on, as a user runs it); then
# `dragsim analyze` replays the window (CKPT + EVERY .. STEPS) with fields and surface flow
# (force chains write files and a plot per frame, so they are a cost of output, not of replay). The replay restores the checkpoint at CKPT (the nearest one strictly before
# the window: forces need one replayed step) and steps STEPS - CKPT steps; the live cost of
# as many steps comes from the live run's own loop time. Both single-threaded, pinned to the
# same core, alternated REPEATS times; the medians are reported.
# Usage: tests/bench/replay_cost.sh [steps] [ckpt]   (needs build/dragsim)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
steps=${1:-6000}; ckpt=${2:-2000}; every=100
repeats=${BENCH_REPEATS:-3}; core=${BENCH_CORE:-0}
work=${BENCH_WORK:-/tmp/dragsim_replay_cost}
bin="$root/build/dragsim"
mkdir -p "$work"
field() { /usr/bin/python3 -c "import json,sys; d=json.load(open('$1/summary.json')); print(eval('d' + sys.argv[1]))" "$2"; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}'; }
# One packing for all runs (its making is not part of either cost).
"$bin" run "$root/scenarios/base.toml" --out "$work/pack" --force --quiet --steps 0 >/dev/null
live_ns=(); ratio=(); total=()
for r in $(seq "$repeats"); do
  rm -rf "$work/live"
  taskset -c "$core" "$bin" branch "$work/pack/checkpoints/step_000000000000.h5" --out "$work/live" --force --quiet \
    --steps "$steps" --set output.checkpoint_every="$ckpt" >/dev/null
  ns=$(field "$work/live" "['ns_per_particle_step']"); n=$(field "$work/live" "['particles']")
  live_s=$(awk "BEGIN {print $ns * 1e-9 * $n * ($steps - $ckpt)}")
  rm -rf "$work/live/fields" "$work/live/surface" "$work/live/chains"
  start=$(date +%s.%N)
  out=$(taskset -c "$core" "$bin" analyze "$work/live" --from $((ckpt + every)) --to "$steps" --every "$every" \
    --fields --surface 2>/dev/null)
  end=$(date +%s.%N)
  # The pass (restore, steps, observers) as analyze times it, and the whole command with its
  # file writes and matplotlib plots.
  pass_s=$(echo "$out" | sed -n 's/.*replayed in \([0-9.]*\) s.*/\1/p')
  total_s=$(awk "BEGIN {print $end - $start}")
  live_ns+=("$ns"); ratio+=("$(awk "BEGIN {print $pass_s / $live_s}")"); total+=("$(awk "BEGIN {print $total_s / $live_s}")")
  printf "set %d: live %s ns per particle-step (%.2f s for %d steps); analyze pass %.2f s (%.3fx), whole command %.2f s (%.3fx)\n" \
    "$r" "$ns" "$live_s" $((steps - ckpt)) "$pass_s" "$(awk "BEGIN {print $pass_s / $live_s}")" "$total_s" \
    "$(awk "BEGIN {print $total_s / $live_s}")"
done
echo "median live: $(printf '%s\n' "${live_ns[@]}" | median) ns per particle-step; median pass / live: $(printf '%s\n' "${ratio[@]}" | median); median whole command / live: $(printf '%s\n' "${total[@]}" | median)"
