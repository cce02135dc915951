#!/usr/bin/env bash
# A one-node SLURM cluster on this machine, for the tests of `wldm` on a real scheduler.
#
#   scripts/local-slurm.sh start   install slurm-wlm and munge (Debian) if missing, write a config for this
#                                  host under $WLDM_SLURM_DIR (default /tmp/wldm-slurm), start munged,
#                                  slurmctld and slurmd, wait until the node takes jobs, print their PIDs
#   scripts/local-slurm.sh install install slurm-wlm and munge only (what .ci/run does before the tests)
#   scripts/local-slurm.sh env     the environment a client needs (SLURM_CONF=...), for `eval "$(...)"`
#   scripts/local-slurm.sh stop    stop the daemons this script started, by the PIDs it recorded, and nothing else
set -euo pipefail

DIR="${WLDM_SLURM_DIR:-/tmp/wldm-slurm}"
CONF="$DIR/slurm.conf"
PIDS="$DIR/pids"

need_root() {
  if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null 2>&1 && echo sudo || { echo "local-slurm: needs root (or sudo)" >&2; exit 1; }
  fi
}

install() {
  if command -v slurmctld >/dev/null 2>&1 && command -v munged >/dev/null 2>&1; then
    return
  fi
  local sudo
  sudo="$(need_root)"
  echo "installing slurm-wlm and munge (Debian packages)"
  $sudo apt-get update -qq >/dev/null || true
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq slurm-wlm munge >/dev/null
}

write_config() {
  local host cpus memory
  host="$(hostname -s)"
  cpus="$(nproc)"
  memory="$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)"
  mkdir -p "$DIR/state" "$DIR/spool" "$DIR/munge"
  chmod 700 "$DIR/munge"
  cat > "$CONF" <<EOF
ClusterName=wldm-local
SlurmctldHost=$host
SlurmUser=$(id -un)
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$DIR/munge/munge.socket
CredType=cred/munge
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/slurmctld.log
SlurmdLogFile=$DIR/slurmd.log
SlurmctldPort=${WLDM_SLURMCTLD_PORT:-16817}
SlurmdPort=${WLDM_SLURMD_PORT:-16818}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=2048
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$DIR/jobs.txt
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
MinJobAge=300
KillWait=5
NodeName=$host CPUs=$cpus RealMemory=$memory State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=FORCE:4
EOF
}

start() {
  install
  if [ -f "$PIDS" ] && xargs -r kill -0 < "$PIDS" 2>/dev/null; then
    echo "local-slurm: already running ($(tr '\n' ' ' < "$PIDS")); SLURM_CONF=$CONF"
    return
  fi
  local t0
  t0=$(date +%s)
  write_config
  rm -f "$PIDS" "$DIR"/*.pid
  # munge: our own socket and pid file, so that a system munged (if any) is left alone
  munged --force --socket="$DIR/munge/munge.socket" --pid-file="$DIR/munged.pid" \
    --log-file="$DIR/munged.log" --seed-file="$DIR/munge/seed" --key-file=/etc/munge/munge.key
  SLURM_CONF="$CONF" slurmctld -f "$CONF"
  SLURM_CONF="$CONF" slurmd -f "$CONF"
  for f in munged slurmctld slurmd; do
    for _ in $(seq 50); do [ -s "$DIR/$f.pid" ] && break; sleep 0.1; done
    cat "$DIR/$f.pid" >> "$PIDS"
  done
  for _ in $(seq 120); do
    if SLURM_CONF="$CONF" sinfo -h -o %T 2>/dev/null | grep -qx "idle"; then
      echo "local-slurm: started munged, slurmctld, slurmd (PIDs $(tr '\n' ' ' < "$PIDS")) in $(( $(date +%s) - t0 )) s"
      echo "SLURM_CONF=$CONF"
      return
    fi
    sleep 0.5
  done
  echo "local-slurm: the node did not come up; logs in $DIR" >&2
  stop
  exit 1
}

job_steps() {  # the slurmstepd processes of this cluster's jobs: slurmd passed them its SLURM_CONF
  for pid in $(pgrep -x slurmstepd || true); do
    if tr '\0' '\n' < "/proc/$pid/environ" 2>/dev/null | grep -qx "SLURM_CONF=$CONF"; then echo "$pid"; fi
  done
  return 0
}

kill_tree() {  # a process and everything under it, children first
  local child
  for child in $(pgrep -P "$1" || true); do kill_tree "$child"; done
  kill "$1" 2>/dev/null || true
}

stop() {
  [ -f "$PIDS" ] || { echo "local-slurm: nothing started here ($PIDS missing)"; return; }
  # the jobs still running on this cluster (a requeued job's first steps among them) before its daemons
  steps=$(job_steps)
  for pid in $steps; do kill_tree "$pid"; done
  for pid in $steps; do for _ in $(seq 25); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done; kill -9 "$pid" 2>/dev/null || true; done
  # slurmd and slurmctld first, munged last: each by the PID recorded when it started
  tac "$PIDS" | while read -r pid; do kill "$pid" 2>/dev/null || true; done
  # each daemon gets 10 s to save its state and exit (slurmctld is the slow one under load), then SIGKILL
  while read -r pid; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
    kill -9 "$pid" 2>/dev/null || true
  done < "$PIDS"
  echo "local-slurm: stopped PIDs $(tr '\n' ' ' < "$PIDS")"
  rm -f "$PIDS"
}

case "${1:-start}" in
  start) start ;;
  install) install ;;
  stop) stop ;;
  env) echo "export SLURM_CONF=$CONF" ;;
  *) echo "usage: $0 start|stop|install|env" >&2; exit 2 ;;
esac
