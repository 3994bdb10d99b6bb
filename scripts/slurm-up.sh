#!/usr/bin/env bash
# Brings up a one-node Slurm cluster on this machine from the distribution's packages (munge,
# slurmctld, slurmd, the client commands), for the cluster test and for trying
# scripts/slurm-batch.sh without a cluster. Idempotent: a cluster already answering is left
# as it is. Needs root (or sudo) and apt-get; no systemd (the daemons are started directly).
#
#   scripts/slurm-up.sh            # install if missing, configure, start, wait until idle
#
# The configuration is generated for this host (`slurmd -C`: its CPUs and memory) into
# /etc/slurm/slurm.conf, marked as ours; a slurm.conf written by anyone else is never touched.
set -euo pipefail

sudo=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null 2>&1 || { echo "slurm-up: need root (or sudo)" >&2; exit 1; }
  sudo="sudo"
fi

# A cluster that answers with an idle or busy node is ready.
ready() {
  command -v sinfo >/dev/null 2>&1 || return 1
  sinfo -h -o '%T' 2>/dev/null | grep -Eq '^(idle|mixed|allocated)'
}
if ready; then
  exit 0
fi

packages=(munge slurmctld slurmd slurm-client)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  command -v apt-get >/dev/null 2>&1 || {
    echo "slurm-up: missing ${missing[*]} and no apt-get here; install them with your package manager" >&2
    exit 1
  }
  echo "slurm-up: installing ${missing[*]}" >&2
  export DEBIAN_FRONTEND=noninteractive
  $sudo apt-get update -qq
  $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

conf=/etc/slurm/slurm.conf
marker="# Written by trepan's scripts/slurm-up.sh"
if [ -e "$conf" ] && ! head -1 "$conf" | grep -qF "$marker"; then
  echo "slurm-up: $conf exists and is not ours; start that cluster's daemons instead" >&2
  exit 1
fi
host=$(hostname -s)
# `slurmd -C` prints this node's line (CPUs, sockets, cores, memory) as Slurm sees it.
node=$(slurmd -C | head -1)
case "$node" in
  NodeName=*) ;;
  *) echo "slurm-up: slurmd -C printed no node line: $node" >&2; exit 1 ;;
esac
tmp=$(mktemp)
cat >"$tmp" <<EOF
$marker for this host; rewritten on every bring-up.
ClusterName=trepan
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
# No cgroup hierarchy to rely on in containers: track processes by their parent.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
JobAcctGatherType=jobacct_gather/none
# A requeued task starts again at once (the test requeues one mid-run).
KillWait=10
MinJobAge=300
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
$sudo install -m 644 "$tmp" "$conf"
rm -f "$tmp"
$sudo mkdir -p /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
$sudo install -d -o munge -g munge -m 755 /run/munge

if ! pgrep -x munged >/dev/null; then
  [ -s /etc/munge/munge.key ] || $sudo runuser -u munge -- /usr/sbin/mungekey --create
  $sudo runuser -u munge -- /usr/sbin/munged
fi
# A daemon from an earlier bring-up runs with the old configuration: restart both.
$sudo pkill -x slurmctld 2>/dev/null || true
$sudo pkill -x slurmd 2>/dev/null || true
sleep 1
$sudo /usr/sbin/slurmctld
$sudo /usr/sbin/slurmd

for _ in $(seq 1 60); do
  if ready; then
    echo "slurm-up: one-node cluster '$host' up ($(sinfo -h -o '%c CPUs, %m MB'))" >&2
    exit 0
  fi
  sleep 1
done
echo "slurm-up: the node did not come up within 60 s; sinfo says:" >&2
sinfo -N -l >&2 || true
tail -20 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log >&2 || true
exit 1
