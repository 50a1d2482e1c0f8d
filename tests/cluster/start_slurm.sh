#!/usr/bin/env bash
# Bring up a one-node SLURM on this machine from Debian's packages (slurm-wlm, munge).
# Exit 0: sinfo shows the node idle; prints "STARTED" if this script started the daemons.
# Exit 3: this machine cannot run it (not root, no apt-get); prints why on one line.
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then echo "cannot start SLURM: not root"; exit 3; fi
if ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
  if ! command -v apt-get >/dev/null 2>&1; then echo "cannot start SLURM: no apt-get"; exit 3; fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -qq slurm-wlm munge >/dev/null 2>&1 || { apt-get update -qq >/dev/null 2>&1; apt-get install -y -qq slurm-wlm munge >/dev/null 2>&1; } \
    || { echo "cannot start SLURM: apt-get install slurm-wlm munge failed"; exit 3; }
fi
started=""
# munge: a 1024-byte key owned by munge, mode 400; munged runs as munge.
mkdir -p /etc/munge /run/munge /var/lib/munge /var/log/munge
if [ ! -s /etc/munge/munge.key ]; then dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none; fi
chown munge:munge /etc/munge/munge.key /run/munge /var/lib/munge /var/log/munge
chmod 400 /etc/munge/munge.key
if ! pgrep -x munged >/dev/null; then runuser -u munge -- munged; started="munged"; fi
host=$(hostname -s)
cpus=$(nproc)
mem=$(( $(free -m | awk '/^Mem:/{print $2}') - 1024 ))
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=avatar
SlurmctldHost=${host}
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ReturnToService=2
MpiDefault=none
NodeName=${host} CPUs=${cpus} RealMemory=${mem} State=UNKNOWN
PartitionName=debug Nodes=${host} Default=YES MaxTime=INFINITE State=UP
CONF
if ! pgrep -x slurmctld >/dev/null; then slurmctld; started="$started slurmctld"; fi
if ! pgrep -x slurmd >/dev/null; then slurmd; started="$started slurmd"; fi
for _ in $(seq 60); do
  if sinfo -h -o %T 2>/dev/null | grep -qE "idle|mixed|alloc"; then
    echo "STARTED:${started}"
    exit 0
  fi
  scontrol update nodename="${host}" state=resume >/dev/null 2>&1 || true
  sleep 1
done
echo "cannot start SLURM: the node never became idle ($(sinfo -h -o %T 2>&1 | head -1))"
exit 3
