#!/bin/bash
# The reproduction's pipeline on a tiny box (REPRODUCE_SMOKE=1 tools/reproduce.sh, under a
# minute): every sweep, the analyses, the fits, dragsim yield and the plots must produce their
# files. The physics of so small a box means nothing; the pipeline must not break.
# Usage: test_smoke.sh BUILD/dragsim SOURCE_DIR
set -euo pipefail
bin=$1 src=$2
log=$(mktemp)
trap 'rm -f "$log"' EXIT
REPRODUCE_SMOKE=1 DRAGSIM_BIN="$bin" "$src/tools/reproduce.sh" >"$log" 2>&1 || { cat "$log"; echo "FAIL: reproduce.sh exited $?"; exit 1; }
fig=$(sed -n 's/^figures in //p' "$log")
[ -d "$fig" ] || { cat "$log"; echo "FAIL: no figures folder reported"; exit 1; }
runs=$(dirname "$fig")
trap 'rm -f "$log"; rm -rf "$(dirname "$runs")"' EXIT
if grep -q "^NOTE" "$log"; then grep "^NOTE" "$log"; echo "FAIL: a step of the pipeline failed"; exit 1; fi
for f in fig4_drag_law.png fig6_yield.png theta0_vs_V.png yield_fit.json chains_phi0.82_F0.8.png \
         fields_phi0.76_F0.35_mu0_seed1.png; do
  [ -s "$fig/$f" ] || { echo "FAIL: $fig/$f missing"; exit 1; }
done
/usr/bin/python3 - "$runs" <<'PY'
import json, sys
y = json.load(open(sys.argv[1] + "/yield_probes/yield.json"))
assert len(y["densities"]) == 5, y["densities"]
for d in y["densities"]:
    assert "F0_direct" in d and d["bracket"][0] <= d["F0_direct"] <= d["bracket"][1], d
    assert all(p["class"] in ("stuck", "flowing") for p in d["probes"]), d
f = json.load(open(sys.argv[1] + "/figures/yield_fit.json"))
assert len(f["densities"]) == 5, f
print("smoke: pipeline complete;", len(y["densities"]), "densities with a direct F0")
PY
