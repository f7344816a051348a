#!/bin/bash
# Runs LAMMPS (Debian `lammps`, pair_style granular) and dragsim on the same scene, from the
# same grains, and compares the tracer's trajectory: bench.sh's periodic phi = 0.80 packing,
# F_ex = 0.5, no rolling resistance (LAMMPS has none), free tracer spin, 20000 steps.
# Exits 1 when the mean tracer speed over t in [20, 40] differs from LAMMPS's by more than
# TOLERANCE (default 0.02: the 2% the README states; the two codes' trajectories part after a
# few tau, so only the mean speed is compared).
# Usage: compare_lammps.sh [mu_s] [workdir]     (needs build/dragsim; installs lammps if missing)
set -euo pipefail
mus=${1:-0.2}
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
work=${2:-$(mktemp -d)}
command -v lmp >/dev/null || { apt-get update >/dev/null && apt-get install -y lammps >/dev/null; }
mkdir -p "$work"
cp "$root/../shared/peers/lammps/in.pack" "$here/in.validate" "$work/"
cd "$work"
[ -f pack_0.80.data ] || lmp -in in.pack -var phi 0.80 -log pack.log >/dev/null
lmp -in in.validate -var phi 0.80 -var Fex 0.5 -var nsteps 20000 -var mus "$mus" -log "val_$mus.log" >/dev/null
"$root/build/dragsim" run "$root/scenarios/bench/periodic_lammps.toml" --initial grains_0.80.data \
  --out "dragsim_$mus" --force --quiet --steps 20000 --set tracer.force=0.5 --set "grains.mu_s=$mus" \
  --set tracer.rotation=free --set output.sample_every=100
/usr/bin/python3 - "$mus" "${TOLERANCE:-0.02}" <<'PY'
import sys, numpy as np
mus, tolerance = sys.argv[1], float(sys.argv[2])
l = np.loadtxt(f"tracer_0.5_{mus}.txt", comments="#")
o = np.genfromtxt(f"dragsim_{mus}/tracer.csv", delimiter=",", names=True)
print(f"mu_s = {mus}: time, tracer x and vx, LAMMPS then dragsim")
for t in (5, 10, 20, 30, 40):
    li = np.argmin(abs(l[:, 0] - t)); oi = np.argmin(abs(o["time"] - t))
    print(f"  t = {t:3d}  lammps x = {l[li,1]:.5f} vx = {l[li,2]:.5f}   dragsim x = {o['x'][oi]:.5f} vx = {o['vx'][oi]:.5f}")
lm = -l[l[:, 0] >= 20, 2].mean(); om = -o["vx"][o["time"] >= 20].mean()
print(f"  mean V over t in [20, 40]: lammps {lm:.5f}, dragsim {om:.5f}, ratio {om / lm:.4f}")
if abs(om / lm - 1) > tolerance:
    sys.exit(f"FAIL: dragsim's mean tracer speed differs from LAMMPS's by {100 * abs(om / lm - 1):.1f}% "
             f"(tolerance {100 * tolerance:.0f}%)")
print(f"  OK: within {100 * tolerance:.0f}%")
PY
