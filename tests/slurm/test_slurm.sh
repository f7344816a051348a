#!/bin/bash
# A sweep through a real single-node Slurm (Debian's slurm-wlm and munge, as root), against
# the same sweep run locally: `dragsim collect` must give the local table byte for byte.
# Starts munged, slurmctld and slurmd in a temporary folder and stops exactly what it started.
# Exit 77 (ctest's skip) only when not run as root (the daemons need it). tools/setup.sh
# installs Slurm and munge, so a missing command or a daemon that does not start is a broken
# setup and fails the test.
# Usage: test_slurm.sh DRAGSIM_BINARY SOURCE_DIR
set -uo pipefail
bin=$1; src=$2
skip() { echo "NOTICE: Slurm test skipped: $*"; exit 77; }
fail() { echo "FAIL: $*"; exit 1; }
[ "$(id -u)" = 0 ] || skip "needs root to run the daemons"
for c in munged slurmctld slurmd sbatch squeue sinfo; do command -v "$c" >/dev/null || fail "$c not installed (tools/setup.sh installs slurm-wlm and munge)"; done
id munge >/dev/null 2>&1 || fail "no munge user (is munge installed?)"

T=$(mktemp -d /tmp/dragsim_slurm.XXXXXX)
chmod 755 "$T"
cleanup() {
  for p in "$T/slurmd.pid" "$T/slurmctld.pid" "$T/munged.pid"; do
    [ -f "$p" ] && kill "$(cat "$p")" 2>/dev/null
  done
  sleep 1
  for p in "$T/slurmd.pid" "$T/slurmctld.pid" "$T/munged.pid"; do
    [ -f "$p" ] && kill -9 "$(cat "$p")" 2>/dev/null
  done
  rm -rf "$T"
}
trap cleanup EXIT

# munge: a key of 1024 random bytes, owner munge, mode 400; munged as the munge user.
mkdir -p "$T/munge"
dd if=/dev/urandom of="$T/munge/munge.key" bs=1024 count=1 status=none
chown -R munge: "$T/munge"; chmod 755 "$T/munge"; chmod 400 "$T/munge/munge.key"
runuser -u munge -- munged --key-file="$T/munge/munge.key" --socket="$T/munge/munge.socket" \
  --pid-file="$T/munge/munged.pid" --log-file="$T/munge/munged.log" --seed-file="$T/munge/munged.seed" \
  || fail "munged did not start"
sleep 0.5
cp "$T/munge/munged.pid" "$T/munged.pid"

host=$(hostname -s)
mkdir -p "$T/state" "$T/spool"
cat > "$T/slurm.conf" <<CONF
ClusterName=dragsimtest
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$T/munge/munge.socket
SlurmctldPort=6917
SlurmdPort=6918
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
MpiDefault=none
ReturnToService=2
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
NodeName=$host CPUs=2 State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$T/slurm.conf
slurmctld || { tail -5 "$T/slurmctld.log" 2>/dev/null; fail "slurmctld did not start"; }
slurmd || fail "slurmd did not start"
for i in $(seq 1 60); do
  sinfo -h -o %t 2>/dev/null | grep -qE "idle|mix|alloc" && break
  sleep 0.5
done
sinfo -h -o %t | grep -qE "idle|mix|alloc" || { cat "$T/slurmctld.log" | tail -5; echo "FAIL: the node never came up"; exit 1; }

manifest() {  # name out
  cat > "$T/$1" <<MAN
[sweep]
scenario = "$src/scenarios/demo.toml"
out = "$2"
phi = [0.74, 0.76]
force = [0.5, 1.0]
seed = [1, 2]
steps = 1500
set = ["box.lx=40", "box.ly=30", "tracer.diameter=6"]
MAN
}
manifest slurm.toml slurm_out
manifest local.toml local_out
"$bin" sweep "$T/slurm.toml" --emit-slurm "$T/submit.sh" || { echo "FAIL: --emit-slurm"; exit 1; }
bash "$T/submit.sh" || { echo "FAIL: submission"; exit 1; }
for i in $(seq 1 240); do
  [ -z "$(squeue -h 2>/dev/null)" ] && break
  sleep 0.5
done
[ -z "$(squeue -h)" ] || { squeue; echo "FAIL: the job arrays did not finish in 2 minutes"; exit 1; }
"$bin" collect "$T/slurm.toml" || { echo "FAIL: collect"; ls "$T/slurm_out"; cat "$T"/slurm_out/slurm-*.log 2>/dev/null | tail; exit 1; }
"$bin" sweep "$T/local.toml" --workers 2 >/dev/null 2>&1 || { echo "FAIL: local sweep"; exit 1; }
if cmp "$T/slurm_out/results.csv" "$T/local_out/results.csv"; then
  echo "OK: the Slurm array's collected table equals the local sweep's ($(($(wc -l < "$T/local_out/results.csv") - 1)) points)"
else
  diff "$T/slurm_out/results.csv" "$T/local_out/results.csv" | head; echo "FAIL: tables differ"; exit 1
fi
