#!/usr/bin/env bash
# A throw-away single-node Slurm (Debian's slurm-wlm) in a folder, for tests:
#   scripts/slurm-local.sh start DIR   writes DIR/slurm.conf, starts slurmctld + slurmd in the
#                                      foreground mode (-D) in the background, waits until the
#                                      node is idle, prints `export SLURM_CONF=DIR/slurm.conf`
#   scripts/slurm-local.sh stop DIR    stops both daemons by their PIDs
# No munge: auth/none + cred/none on a closed single node; proctrack/linuxproc and task/none
# because the cgroup plugins fail in sandboxes.
set -euo pipefail
cmd=${1:?start|stop}; dir=$(mkdir -p "${2:?folder}" && cd "$2" && pwd)
conf="$dir/slurm.conf"
case "$cmd" in
start)
  host=$(hostname -s)
  port=$(( 20000 + RANDOM % 20000 ))
  mkdir -p "$dir/state" "$dir/spool"
  cat > "$conf" <<CONF
ClusterName=uapa-test
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=$(id -un)
SlurmdUser=$(id -un)
AuthType=auth/none
CredType=cred/none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 512 )) State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF="$conf"
  slurmctld -D -f "$conf" > "$dir/slurmctld.out" 2>&1 &
  echo $! > "$dir/ctld.pid"
  slurmd -D -f "$conf" > "$dir/slurmd.out" 2>&1 &
  echo $! > "$dir/d.pid"
  for _ in $(seq 1 100); do
    if sinfo -h -o %T 2>/dev/null | grep -qE "^idle"; then
      echo "export SLURM_CONF=$conf"
      exit 0
    fi
    sleep 0.2
  done
  echo "slurm did not come up; see $dir/slurmctld.log and $dir/slurmd.log" >&2
  exit 1
  ;;
stop)
  for p in "$dir/d.pid" "$dir/ctld.pid"; do
    [ -f "$p" ] && kill "$(cat "$p")" 2>/dev/null || true
  done
  ;;
*) echo "usage: $0 start|stop DIR" >&2; exit 2 ;;
esac
