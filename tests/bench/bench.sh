#!/bin/bash
# dragsim's benchmark: the drag scene of ../shared/peers/lammps/bench.sh (phi = 0.80,
# frictional, 210 x 105, D = 10 tracer, F_ex = 0.2, dt = 0.002, 5000 steps), timed beside
# LAMMPS in the same session, plus the full MODEL.md scene, a frictionless and a mu = 1e-3
# scene, threads, output cost and marginal memory. Writes tests/bench/results/<date>.md.
# Usage: tests/bench/bench.sh [steps]     (needs build/dragsim; installs lammps if missing)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
steps=${1:-5000}
work=${BENCH_WORK:-/tmp/dragsim_bench}
mkdir -p "$work"
bin="$root/build/dragsim"
[ -x "$bin" ] || "$root/tools/setup.sh"
# Timings here move by 10-20% from run to run (a shared virtual machine), so every timed
# scene, LAMMPS's included, is run `repeats` times and its fastest run is reported.
repeats=${BENCH_REPEATS:-3}
lammps_line=""; lammps_ns=""
for _ in $(seq "$repeats"); do
  line=$(bash "$root/../shared/peers/lammps/bench.sh" 1 "$work/lammps")
  ns_value=$(echo "$line" | sed -n 's/.*ns_per_particle_step=\([0-9.]*\).*/\1/p')
  if [ -z "$lammps_ns" ] || awk "BEGIN {exit !($ns_value < $lammps_ns)}"; then lammps_ns=$ns_value; lammps_line=$line; fi
done
pack="$work/lammps/pack_0.80.data"

field() { /usr/bin/python3 -c "import json,sys; d=json.load(open('$1/summary.json')); print(eval('d' + sys.argv[1]))" "$2"; }
run() {  # name scenario extra-args...: the fastest of `repeats` runs is kept in $work/$name
  local name=$1 scen=$2; shift 2
  local best=""
  for _ in $(seq "$repeats"); do
    "$bin" run "$root/scenarios/bench/$scen" --out "$work/$name.try" --force --quiet --steps "$steps" "$@" >/dev/null 2>&1
    local t; t=$(field "$work/$name.try" "['ns_per_particle_step']")
    if [ -z "$best" ] || awk "BEGIN {exit !($t < $best)}"; then best=$t; rm -rf "$work/$name"; mv "$work/$name.try" "$work/$name"; fi
  done
  rm -rf "$work/$name.try"
  printf "| %s | %s | %.1f | %.0f | %.0f |\n" "$name" "$(field "$work/$name" "['particles']")" \
    "$(field "$work/$name" "['ns_per_particle_step']")" "$(field "$work/$name" "['steps_per_second']")" \
    "$(field "$work/$name" "['memory']['rss_bytes_per_particle']")"
}
ns() { field "$work/$1" "['ns_per_particle_step']"; }
# ns per particle-step of one run of the bench scene with these extra arguments; with
# PIN=N set, the run is pinned to core N.
scene_ns() {
  local pin=()
  [ -n "${PIN:-}" ] && pin=(taskset -c "$PIN")
  "${pin[@]}" "$bin" run "$root/scenarios/bench/periodic_lammps.toml" --initial "$pack" --out "$work/pair.try" \
    --force --quiet --steps "$steps" "$@" >/dev/null 2>&1
  field "$work/pair.try" "['ns_per_particle_step']"
  rm -rf "$work/pair.try"
}
# Two settings of the bench scene, alternated run by run, so that a slow spell of the VM
# (which can last minutes) falls on both: prints ns(a) / ns(b) of one such pair. The
# medians of these ratios are reported beside the ratios of the fastest runs.
pair_ratio() {  # extra arguments of run a, then of run b (each one word-split string)
  local a b
  # shellcheck disable=SC2086
  a=$(scene_ns $1); b=$(scene_ns $2)
  awk "BEGIN {printf \"%.4f\", $a / $b}"
}
# One thread on each core in turn, then two threads: ns of the faster one-thread run over
# ns of the two-thread run. This VM's vCPUs are not always equal (one can run 1.5 to 2 times
# slower for minutes), and an unpinned one-thread run lands on either, which makes a plain
# one/two pair read anything from 1.5 to 2.2.
thread_ratio() {
  local best="" t b
  for cpu in 0 1; do
    t=$(PIN=$cpu scene_ns --threads 1)
    if [ -z "$best" ] || awk "BEGIN {exit !($t < $best)}"; then best=$t; fi
  done
  b=$(scene_ns --threads 2)
  awk "BEGIN {printf \"%.4f\", $best / $b}"
}
alternated_pairs() {
  thread_ratios=(); output_ratios=()
  for _ in $(seq "$pair_repeats"); do
    if command -v taskset >/dev/null && [ "$(nproc)" -ge 2 ]; then
      thread_ratios+=("$(thread_ratio)")
    else
      thread_ratios+=("$(pair_ratio "--threads 1" "--threads 2")")
    fi
    output_ratios+=("$(pair_ratio "--threads 1" "--threads 1 --set output.events=false --set output.checkpoint_every=1000000000")")
  done
}
pair_repeats=${BENCH_PAIR_REPEATS:-7}

out="$here/results/$(date -u +%Y-%m-%dT%H%MZ).md"
{
  echo "# Benchmark $(date -u +%Y-%m-%dT%H:%MZ)"
  echo
  echo "Machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) cores; $(uname -r)."
  echo "Build: g++ -O2 -ffp-contract=off. Steps: $steps; each timing is the fastest of $repeats runs."
  echo
  echo "LAMMPS (same session): \`$lammps_line\`"
  echo
  echo "| scene | bodies | ns/particle-step | steps/s | RSS B/particle |"
  echo "|---|---|---|---|---|"
  run periodic_lammps_T1 periodic_lammps.toml --initial "$pack" --threads 1
  run periodic_lammps_T2 periodic_lammps.toml --initial "$pack" --threads 2
  run periodic_lammps_no_output periodic_lammps.toml --initial "$pack" --threads 1 --set output.events=false --set output.checkpoint_every=1000000000
  run periodic_frictionless periodic_lammps.toml --initial "$pack" --threads 1 --set grains.mu_s=0
  run walls_full_T1 walls_full.toml --threads 1
  run walls_frictionless walls_full.toml --threads 1 --set grains.mu_s=0
  run walls_mu_1e-3 walls_full.toml --threads 1 --set grains.mu_s=0 --set plate.mu=1e-3
  run small_box_for_memory walls_full.toml --threads 1 --set box.lx=105
  # Marginal memory between a 105 x 105 and a 420 x 105 box (the 210 x 105 packing tiled
  # twice), both read from packing files (no packing's freed buffers in the heap): RSS moves
  # by +-0.3 MB from run to run, so a large N2 - N1 keeps that under 15 B per particle.
  "$bin" export "$work/walls_full_T1" --step 0 --out "$work/walls_210.data" >/dev/null
  /usr/bin/python3 "$here/tile_data.py" "$work/walls_210.data" "$work/walls_420.data" 2
  "$bin" export "$work/small_box_for_memory" --step 0 --out "$work/walls_105.data" >/dev/null
  run memory_420x105 walls_full.toml --threads 1 --set box.lx=420 --initial "$work/walls_420.data"
  run memory_105x105 walls_full.toml --threads 1 --set box.lx=105 --initial "$work/walls_105.data"
  echo
  echo "Pair loop: $(field "$work/periodic_lammps_T1" "['pair_kernel']") (chosen at run time)."
  echo
  t1=$(ns periodic_lammps_T1); t2=$(ns periodic_lammps_T2); q=$(ns periodic_lammps_no_output)
  fr=$(ns periodic_frictionless)
  alternated_pairs
  /usr/bin/python3 - "$lammps_ns" "$t1" "$t2" "$q" "$fr" "$work" "${thread_ratios[*]}" "${output_ratios[*]}" <<'PY'
import json, statistics, sys
lammps, t1, t2, quiet, fr = map(float, sys.argv[1:6]); work = sys.argv[6]
pairs = [float(r) for r in sys.argv[7].split()]
outputs = [float(r) for r in sys.argv[8].split()]
big = json.load(open(f"{work}/memory_420x105/summary.json")); small = json.load(open(f"{work}/memory_105x105/summary.json"))
marginal = (big["memory"]["rss_bytes"] - small["memory"]["rss_bytes"]) / (big["particles"] - small["particles"])
engine = (big["memory"]["engine_bytes"] - small["memory"]["engine_bytes"]) / (big["particles"] - small["particles"])
print(f"- speed against LAMMPS, one thread, same scene and packing: **{lammps / t1:.2f}x** ({lammps:.1f} / {t1:.1f} ns per particle-step)")
print(f"- two threads against one: {t1 / t2:.2f}x (fastest runs); {statistics.median(pairs):.2f}x median of {len(pairs)} alternated sets "
      f"(each one thread pinned to either core, the faster kept, then two threads; all: {', '.join(f'{r:.2f}' for r in pairs)})")
print(f"- events and checkpoints at default intervals cost {100 * (statistics.median(outputs) - 1):+.1f}% against none, median of "
      f"{len(outputs)} alternated pairs (all: {', '.join(f'{100 * (r - 1):+.1f}%' for r in outputs)}); fastest runs: {100 * (t1 - quiet) / quiet:+.1f}%")
print(f"- frictionless against frictional: {fr / t1:.2f} of the cost")
print(f"- marginal memory: {marginal:.0f} B per particle, (RSS(N2) - RSS(N1)) / (N2 - N1) between the 420 x 105 and 105 x 105 walls scenes ({big['particles']} and {small['particles']} bodies), read from packing files")
print(f"  (RSS moves with the allocator; the engine's own arrays hold {engine:.0f} B per particle, by capacity)")
PY
  echo
  echo "Where the time goes, and what was tried: tests/bench/profile.md."
} | tee "$out"
echo "written: $out"
