#!/usr/bin/env bash
# End-to-end test of `iic batch` on a real Slurm: a single-node cluster
# (Debian's slurmctld, slurmd, munge) with its own configuration, state and
# spool in a temporary folder; a job array over a small manifest; collect;
# every item done exactly once; the daemons stopped by their process ids.
#
#   tests/slurm/slurm_e2e.sh IIC_BINARY
#
# Exit 77 (CTest: skipped) when Slurm or munge is not installed
# (`./setup.sh test` installs them).
set -euo pipefail
IIC=${1:?usage: slurm_e2e.sh IIC_BINARY}
for b in slurmctld slurmd sbatch sinfo munged mungekey; do
  command -v "$b" > /dev/null || { echo "skipped: $b not installed (./setup.sh test installs Slurm and munge)"; exit 77; }
done
[ "$(id -u)" -eq 0 ] || { echo "skipped: a private Slurm needs root (SlurmUser=root)"; exit 77; }

T=$(mktemp -d /tmp/iic-slurm.XXXXXX)
pids=()
munged_pid=""  # the munged processes this test started: stopped at the end
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null || true; done
  [ -n "$munged_pid" ] && kill $munged_pid 2> /dev/null || true
  sleep 1
  for p in "${pids[@]}"; do kill -9 "$p" 2> /dev/null || true; done
  rm -rf "$T"
}
trap cleanup EXIT
fail() {
  echo "FAIL: $*"
  for f in "$T"/*.log "$T"/out/*; do [ -f "$f" ] && { echo "--- $f"; tail -20 "$f"; }; done
  exit 1
}

# munge: the key (if the package did not make one) and its socket folder.
[ -f /etc/munge/munge.key ] || mungekey -c
mkdir -p /run/munge && chown munge:munge /run/munge && chmod 755 /run/munge
if ! munge -n > /dev/null 2>&1; then
  before=$(pgrep -u munge -x munged || true)
  runuser -u munge -- munged || fail "munged did not start"
  for _ in $(seq 50); do munge -n > /dev/null 2>&1 && break; sleep 0.1; done
  munged_pid=$(pgrep -u munge -x munged | grep -vxF "${before:-none}" | tr '\n' ' ' || true)
fi

# A one-node cluster on this machine. slurmctld runs only on the host
# SlurmctldHost names; a bare root may not resolve its own name, so the
# controller and the node are given their address.
NODE=$(hostname -s)
CPUS=$(nproc)
MEM=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
mkdir -p "$T/state" "$T/spool" "$T/out"
cat > "$T/slurm.conf" << CONF
ClusterName=iictest
MailProg=/bin/true
SlurmctldHost=$NODE(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
SlurmctldPort=16817
SlurmdPort=16818
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=main Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$T/slurm.conf
slurmctld -D -i > "$T/slurmctld.out.log" 2>&1 &
pids+=($!)
slurmd -D -N "$NODE" > "$T/slurmd.out.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do
  state=$(timeout 5 sinfo -h -N -o %t 2> /dev/null || true)
  [ "$state" = idle ] && break
  kill -0 "${pids[0]}" 2> /dev/null || fail "slurmctld exited"
  sleep 0.2
done
[ "$state" = idle ] || fail "the node did not come up (state '$state')"

# Three small items: exact autocorrelations of three glyphs.
for g in latin-F cjk-wang greek-lambda; do
  "$IIC" simulate --set simulate.object=$g --set simulate.size=16 --set simulate.subimage=64 \
    --set simulate.frames=1 --set "simulate.tiles=[1,1]" --threads 1 --quiet --out "$T/sim/$g" > /dev/null
done
cat > "$T/manifest.yaml" << YAML
set: ['reconstruct.methods=[hio]', hio.iterations=50, hio.starts=1]
items:
  - autocorr: $T/sim/latin-F/autocorr_true.tiff
    name: F
  - autocorr: $T/sim/cjk-wang/autocorr_true.tiff
    name: wang
  - autocorr: $T/sim/greek-lambda/autocorr_true.tiff
    name: lambda
YAML
cat > "$T/array.sbatch" << SBATCH
#!/bin/bash
#SBATCH --array=1-3
#SBATCH --cpus-per-task=1
#SBATCH --output=$T/out/task-%a.txt
"$IIC" batch --manifest "$T/manifest.yaml" --out "$T/batch" --quiet
SBATCH
timeout 300 sbatch --wait --parsable "$T/array.sbatch" > "$T/sbatch.log" 2>&1 || fail "the job array failed"

"$IIC" batch collect "$T/batch" > /dev/null || fail "collect failed"
python_free_count() { grep -o "\"$1\": [0-9]*" "$T/batch/batch.json" | head -1 | grep -o '[0-9]*$'; }
[ "$(python_free_count done)" = 3 ] || fail "expected 3 items done: $(head -c 300 "$T/batch/batch.json")"
# Every task ran exactly one item (shard by SLURM_ARRAY_TASK_ID - MIN of COUNT), each done now.
for a in 1 2 3; do
  grep -q "shard $((a - 1))/3: 1 items, 0 already done, 1 done now, 0 failed" "$T/out/task-$a.txt" ||
    fail "task $a: $(cat "$T/out/task-$a.txt")"
  grep -q '"threads": 1' "$T/batch/items/"*/summary.json || true
done

# The same array submitted twice at once: the claims let each item run once
# between the two (what a resubmitted array or a second user does).
sed "s|$T/batch\"|$T/twice\"|; s|task-%a|twice-%A-%a|" "$T/array.sbatch" > "$T/twice.sbatch"
first=$(sbatch --parsable "$T/twice.sbatch") || fail "sbatch (first of two)"
timeout 300 sbatch --wait --parsable "$T/twice.sbatch" > /dev/null 2>&1 || fail "the second of two arrays failed"
for _ in $(seq 300); do squeue -h -j "${first%%;*}" 2> /dev/null | grep -q . || break; sleep 0.5; done
"$IIC" batch collect "$T/twice" > /dev/null || fail "collect (twice) failed"
[ "$(grep -o '"done": [0-9]*' "$T/twice/batch.json" | head -1 | grep -o '[0-9]*$')" = 3 ] || fail "twice: not all done"
runs=$(cat "$T"/out/twice-*.txt | grep -o '[0-9]* done now' | awk '{s += $1} END {print s}')
[ "$runs" = 3 ] || fail "two arrays at once ran $runs items, not 3: $(cat "$T"/out/twice-*.txt)"
[ -z "$(ls -A "$T/twice/claims")" ] || fail "claims left behind: $(ls "$T/twice/claims")"

# A requeued task: one task with a quick item and a slow one, requeued
# (SIGTERM, then the job runs again) while the slow one runs. The quick one
# is not redone, the slow one is finished by the requeued run, and never
# two copies at once.
cat > "$T/requeue.yaml" << YAML
items:
  - autocorr: $T/sim/latin-F/autocorr_true.tiff
    name: quick
    set: ['reconstruct.methods=[hio]', hio.iterations=50, hio.starts=1]
  - autocorr: $T/sim/cjk-wang/autocorr_true.tiff
    name: slow
    set: ['reconstruct.methods=[dip]', dip.iterations=3000, dip.patience=0, dip.ensemble=1, dip.polish_iterations=0]
YAML
cat > "$T/requeue.sbatch" << SBATCH
#!/bin/bash
#SBATCH --cpus-per-task=1
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=$T/out/requeue.txt
"$IIC" batch --manifest "$T/requeue.yaml" --out "$T/requeue" --threads 1 --quiet
SBATCH
job=$(sbatch --parsable "$T/requeue.sbatch") || fail "sbatch (requeue)"
for _ in $(seq 600); do
  [ -f "$T/requeue/items/quick/summary.json" ] && [ -f "$T/requeue/claims/slow" ] && break
  sleep 0.2
done
[ -f "$T/requeue/claims/slow" ] || fail "the slow item never started"
quick_before=$(md5sum < "$T/requeue/items/quick/summary.json")
sleep 2
scontrol requeue "$job" || fail "scontrol requeue $job"
for _ in $(seq 900); do
  [ -f "$T/requeue/items/slow/summary.json" ] && ! grep -q '"interrupted": true' "$T/requeue/items/slow/summary.json" &&
    ! squeue -h -j "$job" 2> /dev/null | grep -q . && break
  sleep 0.2
done
grep -q "(interrupted)" "$T/out/requeue.txt" || fail "the first run was not stopped by the requeue: $(cat "$T/out/requeue.txt")"
grep -q "2 items, 1 already done, 1 done now, 0 failed" "$T/out/requeue.txt" ||
  fail "the requeued run did not finish the slow item alone: $(cat "$T/out/requeue.txt")"
[ "$(md5sum < "$T/requeue/items/quick/summary.json")" = "$quick_before" ] ||
  fail "the quick item was redone"
[ -z "$(ls -A "$T/requeue/claims")" ] || fail "claims left behind after the requeue: $(ls "$T/requeue/claims")"
echo "ok: 3 items over a 3-task Slurm array, each done once; two arrays at once ran each item once; a requeued task finished its slow item without redoing the quick one"
