#!/bin/bash
# dragsim's benchmark: the drag scene of ../shared/peers/lammps/bench.sh (phi = 0.80,
# frictional, 210 x 105, D = 10 tracer, F_ex = 0.2, dt = 0.002, 5000 steps), timed beside
# LAMMPS in the same session, plus the full MODEL.md scene, a frictionless and a mu = 1e-3
# scene, threads (and the parallel efficiency), output cost, marginal memory, the LAMMPS ratio
# per core and the cost at up to 971k grains. Writes tests/bench/results/<date>.md.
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
# PIN=N set, the run is pinned to core N (and writes its own directory, so that runs on
# both cores can go at once).
scene_ns() {
  local pin=() out="$work/pair${PIN:-}.try"
  [ -n "${PIN:-}" ] && pin=(taskset -c "$PIN")
  "${pin[@]}" "$bin" run "$root/scenarios/bench/periodic_lammps.toml" --initial "$pack" --out "$out" \
    --force --quiet --steps "$steps" "$@" >/dev/null 2>&1
  field "$out" "['ns_per_particle_step']"
  rm -rf "$out"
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
# Also the parallel efficiency, the fair figure on unequal vCPUs: the two-thread throughput
# over the sum of the one-thread throughputs on each core, (1/T2) / (1/T0 + 1/T1). And the
# ceiling the machine gives at that moment: two independent one-thread runs at once, one
# pinned to each core, over the same sum. On this VM the vCPUs' placement on the host moves:
# in some spells two busy vCPUs slow each other (one ran 10.5 and the other 15.5 ns at once,
# against 10.3 alone), and no code can beat that ceiling.
thread_ratio() {
  local best="" t b t0 t1 c0 c1
  for cpu in 0 1; do
    t=$(PIN=$cpu scene_ns --threads 1)
    if [ "$cpu" = 0 ]; then t0=$t; else t1=$t; fi
    if [ -z "$best" ] || awk "BEGIN {exit !($t < $best)}"; then best=$t; fi
  done
  b=$(scene_ns --threads 2)
  PIN=0 scene_ns --threads 1 >"$work/ceiling0" & PIN=1 scene_ns --threads 1 >"$work/ceiling1"
  wait
  c0=$(cat "$work/ceiling0"); c1=$(cat "$work/ceiling1")
  rm -f "$work/ceiling0" "$work/ceiling1"
  awk "BEGIN {printf \"%.4f:%.4f:%.4f\", $best / $b, (1 / $b) / (1 / $t0 + 1 / $t1), (1 / $c0 + 1 / $c1) / (1 / $t0 + 1 / $t1)}"
}
alternated_pairs() {
  thread_ratios=(); efficiencies=(); ceilings=(); output_ratios=()
  for _ in $(seq "$pair_repeats"); do
    if command -v taskset >/dev/null && [ "$(nproc)" -ge 2 ]; then
      local r; r=$(thread_ratio)
      IFS=: read -r ratio efficiency ceiling <<<"$r"
      thread_ratios+=("$ratio"); efficiencies+=("$efficiency"); ceilings+=("$ceiling")
    else
      thread_ratios+=("$(pair_ratio "--threads 1" "--threads 2")")
    fi
    output_ratios+=("$(pair_ratio "--threads 1" "--threads 1 --set output.events=false --set output.checkpoint_every=1000000000")")
  done
}
pair_repeats=${BENCH_PAIR_REPEATS:-7}
# LAMMPS and dragsim (one thread) pinned to the same core, one after the other, on each
# core in turn: the ratio per core, in the same minutes (a slow vCPU slows both codes, but
# not alike: memory traffic hurts dragsim more). Prints "core lammps dragsim ratio" lines.
per_core_ratios() {
  for _ in $(seq "${BENCH_CORE_REPEATS:-3}"); do
    for cpu in 0 1; do
      local line l d
      line=$(taskset -c "$cpu" bash "$root/../shared/peers/lammps/bench.sh" 1 "$work/lammps")
      l=$(echo "$line" | sed -n 's/.*ns_per_particle_step=\([0-9.]*\).*/\1/p')
      d=$(PIN=$cpu scene_ns --threads 1)
      awk "BEGIN {printf \"%s %.1f %.2f %.2f\\n\", $cpu, $l, $d, $l / $d}"
    done
  done
}
# Flat in N: the bench packing tiled 1, 4, 16 and 64 times along x (15k to 971k grains),
# one thread on core 0, events and checkpoints off, `big_steps` steps each, the sizes
# alternated `BENCH_SIZE_REPEATS` times; prints "grains ns rss_bytes" lines.
big_steps=${BENCH_BIG_STEPS:-500}
size_runs() {
  for k in 4 16 64; do
    [ -f "$work/tile_$k.data" ] || /usr/bin/python3 "$here/tile_data.py" "$pack" "$work/tile_$k.data" "$k"
  done
  for _ in $(seq "${BENCH_SIZE_REPEATS:-2}"); do
    for k in 1 4 16 64; do
      local data=$pack
      [ "$k" = 1 ] || data=$work/tile_$k.data
      taskset -c 0 "$bin" run "$root/scenarios/bench/periodic_lammps.toml" --initial "$data" --out "$work/size.try" --force \
        --quiet --steps "$big_steps" --threads 1 --set box.lx=$((210 * k)) --set output.events=false \
        --set output.checkpoint_every=1000000000 >/dev/null 2>&1
      echo "$(field "$work/size.try" "['particles']") $(field "$work/size.try" "['ns_per_particle_step']") $(field "$work/size.try" "['memory']['rss_bytes']")"
      rm -rf "$work/size.try"
    done
  done
}

# The share of this VM's CPU time that the host took for others ("steal", /proc/stat), from
# here to the end: a busy host makes every timing above slow and noisy.
steal_ticks() { awk '/^cpu /{print $9, $2 + $3 + $4 + $5 + $6 + $7 + $8 + $9}' /proc/stat; }
read -r steal_start total_start <<<"$(steal_ticks)"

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
  # Marginal memory between a 105 x 105 and an 840 x 105 box (the 210 x 105 packing tiled
  # four times), both read from packing files (no packing's freed buffers in the heap): RSS
  # moves by +-0.3 MB from run to run, which over the 420 x 105 box's 22698 more bodies read
  # 260.6 and 275.0 B per particle on the same build (profile.md); 53k more keep it to +-6 B.
  "$bin" export "$work/walls_full_T1" --step 0 --out "$work/walls_210.data" >/dev/null
  /usr/bin/python3 "$here/tile_data.py" "$work/walls_210.data" "$work/walls_840.data" 4
  "$bin" export "$work/small_box_for_memory" --step 0 --out "$work/walls_105.data" >/dev/null
  run memory_840x105 walls_full.toml --threads 1 --set box.lx=840 --initial "$work/walls_840.data"
  run memory_105x105 walls_full.toml --threads 1 --set box.lx=105 --initial "$work/walls_105.data"
  echo
  echo "Pair loop: $(field "$work/periodic_lammps_T1" "['pair_kernel']") (chosen at run time)."
  echo
  t1=$(ns periodic_lammps_T1); t2=$(ns periodic_lammps_T2); q=$(ns periodic_lammps_no_output)
  fr=$(ns periodic_frictionless)
  alternated_pairs
  # Where the host put the two vCPUs (near: a fast round trip), before and after the sets.
  g++ -O2 -fopenmp "$here/barrier_latency.cpp" -o "$work/barrier_latency"
  echo "- $("$work/barrier_latency") (tests/bench/barrier_latency.cpp, after the alternated sets)"
  # The same efficiency with the host's drift cancelled: blocks of 200 steps of the team, of
  # one thread on each core and of two one-thread engines at once, in turn in one process.
  if [ -x "$root/build/tests/dragsim_team_efficiency" ] && [ "$(nproc)" -ge 2 ]; then
    echo "- interleaved in one process (tests/bench/team_efficiency.cpp): $("$root/build/tests/dragsim_team_efficiency" \
      "$root/scenarios/bench/periodic_lammps.toml" "$pack" "${BENCH_INTERLEAVED_ROUNDS:-40}" 200 | tail -1)"
  fi
  cores=$(per_core_ratios | tr '\n' ';')
  sizes=$(size_runs | tr '\n' ';')
  # The 971k / 15k ratio with the host's drift cancelled: both engines in one process, a
  # block of each in turn (size_runs' runs are minutes apart).
  if [ -x "$root/build/tests/dragsim_size_ratio" ]; then
    echo "- 971k / 15k interleaved in one process (tests/bench/size_ratio.cpp): $("$root/build/tests/dragsim_size_ratio" \
      "$root/scenarios/bench/periodic_lammps.toml" "$pack" "$work/tile_64.data" $((210 * 64)) "${BENCH_SIZE_ROUNDS:-20}" 300 100 | tail -1)"
  fi
  # How far the TLB reaches, with huge pages or not (the 971k step touches about 260 MB).
  g++ -O2 "$here/tlb_reach.cpp" -o "$work/tlb_reach"
  echo "- $(taskset -c 0 "$work/tlb_reach" 2>/dev/null || "$work/tlb_reach") (tests/bench/tlb_reach.cpp)"
  /usr/bin/python3 - "$lammps_ns" "$t1" "$t2" "$q" "$fr" "$work" "${thread_ratios[*]}" "${output_ratios[*]}" \
    "${efficiencies[*]:-}" "$cores" "$sizes" "${ceilings[*]:-}" <<'PY'
import json, statistics, sys
lammps, t1, t2, quiet, fr = map(float, sys.argv[1:6]); work = sys.argv[6]
pairs = [float(r) for r in sys.argv[7].split()]
outputs = [float(r) for r in sys.argv[8].split()]
efficiencies = [float(r) for r in sys.argv[9].split()]
cores = [l.split() for l in sys.argv[10].split(";") if l.strip()]
sizes = [l.split() for l in sys.argv[11].split(";") if l.strip()]
ceilings = [float(r) for r in sys.argv[12].split()]
print("- LAMMPS and dragsim (one thread) pinned to the same core, one right after the other:")
print()
print("| core | LAMMPS ns | dragsim ns | LAMMPS / dragsim |")
print("|---|---|---|---|")
for c, l, d, r in cores:
    print(f"| {c} | {l} | {d} | **{r}x** |")
for c in sorted({c for c, *_ in cores}):
    rs = [float(r) for cc, _, _, r in cores if cc == c]
    print(f"\n  core {c}: median {statistics.median(rs):.2f}x, lowest {min(rs):.2f}x over {len(rs)} pairs", end="")
print("\n")
if efficiencies:
    print(f"- parallel efficiency, two-thread throughput over the sum of the one-thread throughputs pinned to each core: "
          f"median {statistics.median(efficiencies):.3f} of {len(efficiencies)} alternated sets (all: {', '.join(f'{e:.3f}' for e in efficiencies)})")
if ceilings:
    print(f"- the machine's ceiling in the same sets, two one-thread runs at once (one per core) over the same sum: "
          f"median {statistics.median(ceilings):.3f} (all: {', '.join(f'{c:.3f}' for c in ceilings)}); "
          f"efficiency over the ceiling: median {statistics.median(e / c for e, c in zip(efficiencies, ceilings)):.3f}")
if sizes:
    by_n = {}
    for n, t, rss in sizes:
        by_n.setdefault(int(n), []).append((float(t), int(rss)))
    small = min(by_n)
    base = min(t for t, _ in by_n[small])
    print(f"- cost against N (the packing tiled along x, one thread on core 0, events off, fastest of {len(by_n[small])}):")
    print()
    print("| grains | ns/particle-step | against 15k | RSS MB |")
    print("|---|---|---|---|")
    for n in sorted(by_n):
        t = min(t for t, _ in by_n[n]); rss = min(r for _, r in by_n[n])
        print(f"| {n} | {t:.2f} | {t / base:.2f} | {rss / 1e6:.0f} |")
    big = max(by_n)
    marginal_big = (min(r for _, r in by_n[big]) - min(r for _, r in by_n[small])) / (big - small)
    print(f"\n  marginal RSS between {small} and {big} grains (events off): {marginal_big:.0f} B per particle")
big = json.load(open(f"{work}/memory_840x105/summary.json")); small = json.load(open(f"{work}/memory_105x105/summary.json"))
marginal = (big["memory"]["rss_bytes"] - small["memory"]["rss_bytes"]) / (big["particles"] - small["particles"])
engine = (big["memory"]["engine_bytes"] - small["memory"]["engine_bytes"]) / (big["particles"] - small["particles"])
print(f"- speed against LAMMPS, one thread, same scene and packing: **{lammps / t1:.2f}x** ({lammps:.1f} / {t1:.1f} ns per particle-step)")
print(f"- two threads against one: {t1 / t2:.2f}x (fastest runs); {statistics.median(pairs):.2f}x median of {len(pairs)} alternated sets "
      f"(each one thread pinned to either core, the faster kept, then two threads; all: {', '.join(f'{r:.2f}' for r in pairs)})")
print(f"- events and checkpoints at default intervals cost {100 * (statistics.median(outputs) - 1):+.1f}% against none, median of "
      f"{len(outputs)} alternated pairs (all: {', '.join(f'{100 * (r - 1):+.1f}%' for r in outputs)}); fastest runs: {100 * (t1 - quiet) / quiet:+.1f}%")
print(f"- frictionless against frictional: {fr / t1:.2f} of the cost")
print(f"- marginal memory: {marginal:.0f} B per particle, (RSS(N2) - RSS(N1)) / (N2 - N1) between the 840 x 105 and 105 x 105 walls scenes ({big['particles']} and {small['particles']} bodies), read from packing files")
print(f"  (RSS moves with the allocator; the engine's own arrays hold {engine:.0f} B per particle, by capacity)")
PY
  read -r steal_end total_end <<<"$(steal_ticks)"
  awk -v s=$((steal_end - steal_start)) -v t=$((total_end - total_start)) \
    'BEGIN {printf "- the host took %.1f%% of this VM'"'"'s CPU time while the timings ran (steal, /proc/stat)\n", (t > 0 ? 100 * s / t : 0)}'
  echo
  echo "Where the time goes, and what was tried: tests/bench/profile.md."
} | tee "$out"
echo "written: $out"
