#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, as root: for CI and for trying the recipe.
#   deploy/slurm/one-node-cluster.sh start    # writes /etc/slurm/slurm.conf, starts munged, slurmctld, slurmd
#   deploy/slurm/one-node-cluster.sh stop     # stops them by their pids
# Needs Debian's slurmctld, slurmd, slurm-client and munge (apt-get install …), and the munge
# key in /etc/munge (the munge package makes one).
set -euo pipefail
state=/run/arsynth-slurm
case "${1:-}" in
start)
  if sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
    echo "slurm is already up: $(sinfo -h -o '%P %D %T %N')"
    exit 0
  fi
  host=$(hostname)
  mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge "$state"
  cat > /etc/slurm/slurm.conf <<CONF
ClusterName=arsynth
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmctldPidFile=$state/slurmctld.pid
SlurmdPidFile=$state/slurmd.pid
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  chown munge:munge /run/munge
  runuser -u munge -- munged --force --pid-file=/run/munge/munged.pid
  cp /run/munge/munged.pid "$state/munged.pid"
  slurmctld
  slurmd
  for _ in $(seq 1 60); do
    if sinfo -h -o %T 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
      echo "slurm is up: $(sinfo -h -o '%P %D %T %N')"
      exit 0
    fi
    sleep 1
  done
  echo "slurm did not come up; its logs:" >&2
  tail -n 20 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log >&2 || true
  exit 1
  ;;
stop)
  for d in slurmd slurmctld munged; do
    if [[ -f "$state/$d.pid" ]]; then kill "$(cat "$state/$d.pid")" 2>/dev/null || true; fi
  done
  ;;
*)
  echo "usage: $0 start|stop" >&2
  exit 2
  ;;
esac
