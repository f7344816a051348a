#!/bin/bash
# Runs the paper's reduced set (scenarios/paper/*_reduced.toml: full box, one seed, 500 to 800
# tau; about an hour on 2 cores) and writes every figure into runs/paper_reduced/figures/.
# Resumable: run it again after an interruption. REPRODUCE_SMOKE=1 runs the same pipeline on
# a tiny box in a minute (for checking the pipeline, not the physics).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bin=${DRAGSIM_BIN:-$root/build/dragsim}  # DRAGSIM_BIN: a frozen copy, so a rebuild cannot change a running sweep
[ -x "$bin" ] || "$root/tools/setup.sh"
workers=${WORKERS:-2}
manifests=(drag_mu0_reduced yield_reduced check_rolling_reduced check_walls_reduced)
src="$root/scenarios/paper"
if [ "${REPRODUCE_SMOKE:-0}" = 1 ]; then
  work=$(mktemp -d)
  for m in "${manifests[@]}"; do
    sed -e "s|\.\./base.toml|$root/scenarios/base.toml|" -e "s|\.\./\.\./runs/paper_reduced|$work/runs|" \
        -e 's/0\.835/0.825/' -e 's/^steps = .*/steps = 2000/' -e 's/^\[sweep\]/[sweep]/' "$src/$m.toml" > "$work/$m.toml"
    # A small box, and the grid's own override list extended with it.
    if grep -q '^set = ' "$work/$m.toml"; then
      sed -i 's/^set = \[/set = ["box.lx=50", "box.ly=50", "tracer.diameter=3", "output.checkpoint_every=500", /' "$work/$m.toml"
    else
      echo 'set = ["box.lx=50", "box.ly=50", "tracer.diameter=3", "output.checkpoint_every=500"]' >> "$work/$m.toml"
    fi
  done
  src=$work
  out="$work/runs"
else
  out="$root/runs/paper_reduced"
fi
steps_of() { sed -n 's/^steps = //p' "$src/$1.toml"; }
for m in "${manifests[@]}"; do
  echo "== sweep $m"
  # A point that fails (a blow-up is refused with its reason in its log.txt) is reported
  # and left out of the figures; the rest of the pipeline goes on.
  "$bin" sweep "$src/$m.toml" --workers "$workers" || echo "NOTE: some points of $m failed; see their log.txt"
done
fig="$out/figures"
mkdir -p "$fig"
steps=$(steps_of drag_mu0_reduced)
tail=$((steps / 6))  # the last sixth of each run (133 tau of 800): the least transient part
echo "== surface flow and separation angle (last sixth of each run)"
for d in "$out"/drag_mu0/phi*; do
  [ -f "$d/summary.json" ] || continue
  "$bin" surface "$d" --from $((steps - tail)) --to "$steps" --every 100 --out "$fig/surface_$(basename "$d")" >/dev/null
done
echo "== fields in the tracer frame (Fig. 2)"
for d in "$out"/drag_mu0/phi0.76_F0.35_mu0_seed1 "$out"/drag_mu0/phi0.76_F0.35_mu0.2_seed1; do
  [ -f "$d/summary.json" ] || { echo "NOTE: $d did not finish: no fields"; continue; }
  "$bin" fields "$d" --from $((steps - tail)) --to "$steps" --every 100 >/dev/null
  # Without matplotlib `fields` writes its data but no PNG: say so and go on.
  cp "$d/fields/fields_$((steps - tail))_$steps.png" "$fig/fields_$(basename "$d").png" ||
    echo "NOTE: no fields figure for $d"
done
echo "== yield-force fits (Figs. 5-6) and force chains (Fig. 5b)"
"$bin" fit $(for d in "$out"/yield/phi*; do [ -f "$d/summary.json" ] && echo "$d"; done) --out "$fig/yield_fit"
echo "== the yield force measured directly (dragsim yield: bisection over branched probes)"
if [ "${REPRODUCE_SMOKE:-0}" = 1 ]; then
  yield_options=(--tolerance 0.1 --probe-tau 4 --window-tau 1)  # the pipeline, not the physics
else
  yield_options=(--tolerance 0.005)
fi
"$bin" yield "$out/yield" --out "$out/yield_probes" --workers "$workers" "${yield_options[@]}" ||
  echo "NOTE: dragsim yield failed; see the probes' log.txt under $out/yield_probes"
ysteps=$(steps_of yield_reduced)
chain_run="$out/yield/phi0.82_F0.8_mu0_seed1"
"$bin" chains "$chain_run" --step "$ysteps" >/dev/null || echo "NOTE: no force chains for $chain_run"
cp "$chain_run/chains/step_$ysteps.png" "$fig/chains_phi0.82_F0.8.png" 2>/dev/null || true
echo "== plots"
/usr/bin/python3 "$root/tools/plot_drag_law.py" "$out" "$fig"
[ "${REPRODUCE_SMOKE:-0}" = 1 ] || /usr/bin/python3 "$root/tools/make_reproduction.py" "$out" "$fig" "$root/REPRODUCTION.md"
echo "figures in $fig"
