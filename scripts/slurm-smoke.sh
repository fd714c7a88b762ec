#!/usr/bin/env bash
# A single-node Slurm on this Debian machine, and the job-array recipe of docs/cli.md run on it:
# a small grid is submitted as an array, one cell is cancelled mid-run (scancel: SIGTERM, then
# SIGKILL after KillWait) and submitted again, and every cell must then match a straight run
# of the same grid (metrics without the wall-clock column, and the 50-episode evaluation).
#
#   sudo scripts/slurm-smoke.sh
#
# Needs root (it installs slurm-wlm and munge from apt and starts their daemons), so it is not
# part of `make test`. It stops the daemons it started when it ends.
set -euo pipefail

if [ "$(id -u)" -ne 0 ]; then
  echo "error: run as root (it installs Slurm and starts its daemons)" >&2
  exit 1
fi
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
work=${ZOO_SLURM_DIR:-$(mktemp -d -t zoo-slurm-smoke.XXXXXX)}
host=$(hostname -s)
cores=$(nproc)

echo "== installing slurm-wlm and munge"
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi

echo "== building zoo"
make -C "$root" mujoco >/dev/null
(cd "$root" && cargo build --release -q)
zoo="$root/target/release/zoo"

rm -rf "$work"
mkdir -p "$work"/{spool,state,log} /etc/slurm /run/munge /var/log/munge /var/lib/munge
if [ ! -s /etc/munge/munge.key ]; then
  mkdir -p /etc/munge
  dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key status=none
fi
chown -R munge:munge /etc/munge /run/munge /var/log/munge /var/lib/munge 2>/dev/null || true
chmod 0400 /etc/munge/munge.key

cat >/etc/slurm/slurm.conf <<EOF
ClusterName=zoo-smoke
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
KillWait=30
SlurmdSpoolDir=$work/spool
StateSaveLocation=$work/state
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
NodeName=$host CPUs=$cores State=UNKNOWN
PartitionName=smoke Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

cleanup() {
  scancel --quiet --user=root 2>/dev/null || true
  [ -f "$work/slurmd.pid" ] && kill "$(cat "$work/slurmd.pid")" 2>/dev/null || true
  [ -f "$work/slurmctld.pid" ] && kill "$(cat "$work/slurmctld.pid")" 2>/dev/null || true
  [ -n "${munged_pid:-}" ] && kill "$munged_pid" 2>/dev/null || true
  pkill -u munge -x munged 2>/dev/null || true
}
trap cleanup EXIT

echo "== starting munged, slurmctld and slurmd on $host ($cores cores)"
su -s /bin/sh munge -c "munged --foreground" &
munged_pid=$!
sleep 1
slurmctld
slurmd
for _ in $(seq 60); do
  sinfo -h -o %T 2>/dev/null | grep -q idle && break
  sleep 1
done
sinfo

# The grid: Hopper, tuned GAIL, 2 seeds, 80 iterations of 1000 pairs, 10-episode evaluations.
grid=(--env hopper --algo gail --seeds 2 --steps 80000 --episodes 10)
cells=$("$zoo" experiment "${grid[@]}" --out "$work/straight" --list | wc -l)

cat >"$work/array.sh" <<EOF
#!/bin/bash
#SBATCH --array=0-$((cells - 1))
#SBATCH --cpus-per-task=1
#SBATCH --output=$work/log/cell-%a.out
cd "$root"
exec "$zoo" experiment ${grid[*]} --out "$work/results" --index "\$SLURM_ARRAY_TASK_ID" --jobs 1
EOF

echo "== submitting the array of $cells cells"
job=$(sbatch --parsable "$work/array.sh")
cell0="$work/results/hopper/gail-s0"
for _ in $(seq 600); do
  rows=$(($(wc -l 2>/dev/null <"$cell0/metrics.csv" || echo 1) - 1))
  [ "$rows" -ge 20 ] && break
  sleep 0.2
done
echo "== cancelling cell 0 at $rows rows (scancel: SIGTERM to every process of the job, SIGKILL after KillWait)"
scancel "${job}_0"
for _ in $(seq 300); do
  squeue -h -j "${job}_0" 2>/dev/null | grep -q . || break
  sleep 0.2
done
stopped_at=$(($(wc -l <"$cell0/metrics.csv") - 1))
echo "   cell 0 stopped at iteration $stopped_at; its log says:"
sed 's/^/   | /' "$work/log/cell-0.out" | tail -2
[ -f "$cell0/eval.json" ] && { echo "error: the cancelled cell was evaluated as done" >&2; exit 1; }

echo "== submitting cell 0 again"
sbatch --parsable --array=0 "$work/array.sh" >/dev/null
while squeue -h 2>/dev/null | grep -q .; do sleep 1; done

echo "== the straight run of the same grid, without Slurm"
"$zoo" experiment "${grid[@]}" --out "$work/straight" --jobs 1 >/dev/null

status=0
for dir in "$work"/straight/hopper/gail-s*; do
  name=$(basename "$dir")
  got="$work/results/hopper/$name"
  if diff <(cut -d, -f1,2,4- "$dir/metrics.csv") <(cut -d, -f1,2,4- "$got/metrics.csv") >/dev/null &&
    cmp -s "$dir/eval.json" "$got/eval.json"; then
    echo "   $name: same metrics and evaluation as the straight run ($(cut -c1-80 "$got/eval.json"))"
  else
    echo "   $name: DIFFERS from the straight run" >&2
    status=1
  fi
done
[ "$status" -eq 0 ] && echo "== smoke test passed" || echo "== smoke test FAILED" >&2
exit "$status"
