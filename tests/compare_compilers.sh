#!/bin/bash
# The same CI scenes through two builds (g++ and clang++) must give the same state digest
# (ARCHITECTURE.md P4), and each must audit the other's run. Usage: compare_compilers.sh BINARY_A BINARY_B
set -euo pipefail
a=$1; b=$2
root=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
common="--quiet --steps 3000 --set box.lx=40 --set box.ly=30 --set tracer.diameter=6 --set tracer.force=0.5"
status=0
while IFS='|' read -r name extra; do
  [ -z "$name" ] && continue
  for bin in "$a" "$b"; do
    tag=$(basename "$(dirname "$bin")")
    # shellcheck disable=SC2086
    "$bin" run "$root/scenarios/base.toml" --out "$work/$name.$tag" $common $extra >/dev/null 2>&1
  done
  da=$(grep -o '"state_digest": "[0-9a-f]*"' "$work/$name.$(basename "$(dirname "$a")")/summary.json")
  db=$(grep -o '"state_digest": "[0-9a-f]*"' "$work/$name.$(basename "$(dirname "$b")")/summary.json")
  if [ "$da" = "$db" ]; then echo "same digest  $name: $da"; else echo "DIFFERENT    $name: $da vs $db"; status=1; fi
done <<'SCENES'
frictional walls|
frictionless walls|--set grains.mu_s=0
plate friction 1e-3|--set grains.mu_s=0 --set plate.mu=1e-3
periodic y, no rolling resistance|--set box.y_boundary=periodic --set contact.rolling_resistance=0
SCENES
# An audit runs with another compiler's build: B audits a run that A made (the arithmetic
# contract matches, so the digests decide), and A audits B's.
for pair in "$a|$b" "$b|$a"; do
  maker=${pair%%|*}; auditor=${pair##*|}
  run="$work/audit.$(basename "$(dirname "$maker")")"
  # shellcheck disable=SC2086
  "$maker" run "$root/scenarios/base.toml" --out "$run" ${common/--steps 3000/--steps 1200} --set output.checkpoint_every=400 \
    --set output.digest_every=100 >/dev/null 2>&1
  if out=$("$auditor" audit "$run" 2>&1); then
    echo "audit ok     $(basename "$(dirname "$auditor")") audits $(basename "$(dirname "$maker")")'s run"
  else
    echo "$out" | tail -5; echo "AUDIT FAILED $(basename "$(dirname "$auditor")") on $(basename "$(dirname "$maker")")'s run"
    status=1
  fi
done
exit $status
