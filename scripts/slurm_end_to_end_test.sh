#!/usr/bin/env bash
# `smokegs batch --emit_slurm` against a real Slurm: starts munged, slurmctld and slurmd on
# this machine (a generated one-node cluster, private ports and folders, run as the
# current user), submits the generated script for two tiny synthetic scenes, waits for
# the array and its summary job, and checks both scenes' evaluations and the summary.
# Exits 77 (ctest: skipped) with a message where Slurm or munge is not installed
# (scripts/install_deps.sh installs slurmctld, slurmd, slurm-client and munge).
#
# Usage: scripts/slurm_end_to_end_test.sh SMOKEGS_BINARY [WORKDIR]
set -euo pipefail
BIN="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
WORK="${2:-$(mktemp -d)}"
PATH="$PATH:/usr/sbin:/sbin"

skip() {
  echo "slurm_end_to_end: SKIPPED: $*"
  exit 77
}
for tool in munged mungekey slurmctld slurmd sbatch squeue scontrol; do
  command -v "$tool" >/dev/null || skip "'$tool' is not installed (scripts/install_deps.sh installs slurmctld slurmd slurm-client munge)"
done

rm -rf "$WORK"
mkdir -p "$WORK"/{munge,state,spool,scenes,ws}
chmod 700 "$WORK" "$WORK/munge"
WORK="$(cd "$WORK" && pwd)"
LOG="$WORK/test.log"
PIDS=()
cleanup() {
  for pid in "${PIDS[@]}"; do kill "$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT
fail() {
  echo "slurm_end_to_end: FAILED: $*"
  for f in "$WORK"/slurmctld.log "$WORK"/slurmd.log "$WORK"/ws/slurm/*.log; do
    [ -f "$f" ] && { echo "--- $f"; tail -n 30 "$f"; }
  done
  exit 1
}

# munge: a private key, socket and daemon.
mungekey --create --keyfile="$WORK/munge/munge.key" >>"$LOG" 2>&1 || fail "mungekey could not create a key"
munged --foreground --force --socket="$WORK/munge/munge.socket" --key-file="$WORK/munge/munge.key" \
  --log-file="$WORK/munge/munged.log" --pid-file="$WORK/munge/munged.pid" \
  --seed-file="$WORK/munge/munged.seed" >>"$LOG" 2>&1 &
PIDS+=($!)

# A one-node cluster on this machine, on ports of its own.
HOST="$(hostname -s)"
USER_NAME="$(id -un)"
PORT=$((20000 + ($$ % 20000)))
CPUS="$(nproc)"
cat >"$WORK/slurm.conf" <<EOF
ClusterName=smokegstest
SlurmctldHost=$HOST(127.0.0.1)
SlurmctldPort=$PORT
SlurmdPort=$((PORT + 1))
SlurmUser=$USER_NAME
SlurmdUser=$USER_NAME
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$WORK/munge/munge.socket
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/slurmctld.log
SlurmdLogFile=$WORK/slurmd.log
SlurmdParameters=config_overrides
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=4096 State=UNKNOWN
PartitionName=smokegs Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$WORK/slurm.conf"
for _ in $(seq 1 50); do [ -S "$WORK/munge/munge.socket" ] && break; sleep 0.1; done
[ -S "$WORK/munge/munge.socket" ] || fail "munged did not start (see $WORK/munge/munged.log)"
slurmctld -D -i -f "$SLURM_CONF" >>"$LOG" 2>&1 &
PIDS+=($!)
slurmd -D -N "$HOST" -f "$SLURM_CONF" >>"$LOG" 2>&1 &
PIDS+=($!)
ready=0
for _ in $(seq 1 100); do
  if sinfo -h -o '%T' 2>/dev/null | grep -Eq '^(idle|mixed)'; then ready=1 && break; fi
  sleep 0.3
done
[ "$ready" = 1 ] || fail "the node did not come up ($(sinfo -h 2>&1 | head -n 3))"

# Two tiny scenes and the generated script.
seed=1
for name in roomA roomB; do
  "$BIN" synthesize_scene --output_path "$WORK/scenes" --preset tiny --seed "$seed" \
    --Synth.scene_name "$name" >>"$LOG" 2>&1 || fail "synthesize_scene $name"
  seed=$((seed + 1))
done
"$BIN" batch --scenes_root "$WORK/scenes" --workspace_root "$WORK/ws" --emit_slurm "$WORK/run.sh" \
  --Slurm.cpus_per_task 1 --Slurm.mem 1G --Slurm.time 00:20:00 --Slurm.partition smokegs \
  --Pipeline.iterations 60 --Pipeline.donor_iterations 30 --Pipeline.donors ensemble_spatial \
  --Pipeline.quiet 1 --Train.eval_every 0 >>"$LOG" 2>&1 || fail "batch --emit_slurm"
submitted="$(bash "$WORK/run.sh" 2>&1)" || fail "submitting: $submitted"
echo "slurm_end_to_end: $(echo "$submitted" | tail -n 1)"

# Wait for the array and the summary job (squeue empty).
for _ in $(seq 1 600); do
  [ -z "$(squeue -h -o '%i' 2>/dev/null)" ] && break
  sleep 1
done
[ -z "$(squeue -h -o '%i')" ] || fail "jobs still queued after 600 s: $(squeue -h)"

for name in roomA roomB; do
  [ -f "$WORK/ws/$name/eval/summary.json" ] || fail "no evaluation of $name (its array task failed?)"
  grep -q "$name" "$WORK/ws/summary/summary.md" || fail "summary.md does not list $name"
done
tasks="$(find "$WORK/ws/slurm" -name '[0-9]*_[0-9]*.log' | wc -l)"
[ "$tasks" -eq 2 ] || fail "expected two array task logs in $WORK/ws/slurm, found $tasks"
ls "$WORK"/ws/slurm/summary_*.log >/dev/null || fail "no summary job log"
echo "slurm_end_to_end: two scenes ran as a Slurm array on a local cluster; summary lists both"
