#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# A single-node Slurm on this machine, for the batch and tiled-fit tests (docs/cluster.md):
#   tests/slurm/cluster.sh start [DIR]   munge key + slurm.conf (this host as controller and node,
#                                        its CPUs and memory), munged, slurmctld, slurmd; waits until
#                                        sinfo shows the node idle; prints the SLURM_CONF to export
#   tests/slurm/cluster.sh stop [DIR]    stops the daemons it started
# As root (the daemons' user here); DIR defaults to /tmp/screenlit-slurm. No accounting
# (no slurmdbd): the job-completion log is a text file, as on a plain slurm.conf.
# Packages: slurm-wlm and munge, from cmake/install-deps.sh.
set -euo pipefail
cmd=${1:-}
R=${2:-/tmp/screenlit-slurm}
[ "$cmd" = start ] || [ "$cmd" = stop ] || { echo "usage: $0 start|stop [DIR]" >&2; exit 2; }
if [ "$(id -u)" -ne 0 ]; then
  echo "slurm: the test cluster's daemons run as root here; run this as root" >&2
  exit 1
fi

stop() {
  for d in slurmd slurmctld; do
    if [ -f "$R/$d.pid" ]; then
      kill "$(cat "$R/$d.pid")" 2>/dev/null || true
    fi
  done
  if [ -f "$R/munged.pid" ]; then
    kill "$(cat "$R/munged.pid")" 2>/dev/null || true
  fi
  for _ in $(seq 50); do
    alive=0
    for d in slurmd slurmctld munged; do
      if [ -f "$R/$d.pid" ] && kill -0 "$(cat "$R/$d.pid")" 2>/dev/null; then alive=1; fi
    done
    [ $alive -eq 0 ] && break
    sleep 0.2
  done
  rm -f "$R"/*.pid
}

if [ "$cmd" = stop ]; then
  stop
  echo "slurm: stopped ($R)"
  exit 0
fi

for b in munged slurmctld slurmd sinfo sbatch; do
  command -v "$b" >/dev/null 2>&1 || [ -x "/usr/sbin/$b" ] || {
    echo "slurm: $b is missing (cmake/install-deps.sh installs slurm-wlm and munge)" >&2; exit 1; }
done
export PATH="$PATH:/usr/sbin"
stop  # a cluster left by an earlier run of this script
rm -rf "$R"
mkdir -p "$R"/state "$R"/spool "$R"/log "$R"/munge
chmod 700 "$R/munge"
host=$(hostname -s)
cpus=$(nproc)
mem_mb=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))

# munge: a private key and socket, so that a system munged (if any) is left alone.
dd if=/dev/urandom of="$R/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$R/munge/munge.key"
munged --key-file="$R/munge/munge.key" --socket="$R/munge/socket" --pid-file="$R/munged.pid" \
       --log-file="$R/log/munged.log" --seed-file="$R/munge/seed" --force
for _ in $(seq 50); do [ -S "$R/munge/socket" ] && break; sleep 0.1; done

cat > "$R/slurm.conf" <<EOF
# A single-node test cluster (tests/slurm/cluster.sh): this host is controller and node.
ClusterName=screenlit-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$R/munge/socket
CredType=cred/munge
StateSaveLocation=$R/state
SlurmdSpoolDir=$R/spool
SlurmctldPidFile=$R/slurmctld.pid
SlurmdPidFile=$R/slurmd.pid
SlurmctldLogFile=$R/log/slurmctld.log
SlurmdLogFile=$R/log/slurmd.log
SlurmctldPort=6917
SlurmdPort=6918
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$R/log/jobcomp.txt
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
MpiDefault=none
MinJobAge=3600
NodeName=$host CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$R/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
for _ in $(seq 120); do
  if sinfo -h -o "%T" 2>/dev/null | grep -qx idle; then
    echo "slurm: up ($host, $cpus CPUs, $mem_mb MiB); export SLURM_CONF=$SLURM_CONF"
    exit 0
  fi
  sleep 0.5
done
echo "slurm: the node did not come up idle within 60 s; the logs:" >&2
tail -n 20 "$R"/log/*.log >&2 || true
stop
exit 1
