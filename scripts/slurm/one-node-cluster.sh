#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for testing the sharded-campaign path for real:
# munge, slurmctld and slurmd from Debian's packages, all state under one folder.
#
#   scripts/slurm/one-node-cluster.sh start STATE_DIR   # installs if needed, starts, waits for the node
#   scripts/slurm/one-node-cluster.sh stop STATE_DIR
#
# After `start`, `export SLURM_CONF=STATE_DIR/slurm.conf` points sbatch/squeue/sinfo at it.
# Needs root (the daemons run jobs as the submitting user) and Debian's package registry.
set -euo pipefail

cmd=${1:?start or stop}
state=$(realpath -m "${2:?state folder}")
conf="$state/slurm.conf"
# munged runs as its own user, which cannot enter a state folder under /root: its socket,
# pid and log live in a folder of their own under /run.
munge="/run/eha-mc-munge"

stop() {
    for pid in "$state"/slurmd.pid "$state"/slurmctld.pid "$munge"/munged.pid; do
        [ -f "$pid" ] && kill "$(cat "$pid")" 2>/dev/null || true
    done
    sleep 1
}

if [ "$cmd" = stop ]; then
    stop
    exit 0
fi
[ "$cmd" = start ] || { echo "usage: $0 start|stop STATE_DIR" >&2; exit 2; }

if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
    || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
    echo "installing Slurm and munge from Debian's packages" >&2
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        slurmctld slurmd slurm-client munge >/dev/null
fi

stop
rm -rf "$state" "$munge"
mkdir -p "$state/ctld" "$state/spool" "$munge"
chown munge:munge "$munge"
chmod 0755 "$munge"

# munge: the package's key, our own socket and pid file, run as its own user.
if [ ! -s /etc/munge/munge.key ]; then
    runuser -u munge -- /usr/sbin/mungekey --create --keyfile=/etc/munge/munge.key
fi
runuser -u munge -- /usr/sbin/munged \
    --socket="$munge/munge.socket.2" \
    --pid-file="$munge/munged.pid" \
    --log-file="$munge/munged.log" \
    --seed-file="$munge/munged.seed"

host=$(hostname -s)
cpus=$(nproc)
cat >"$conf" <<CONF
ClusterName=ehamc
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=16817
SlurmdPort=16818
AuthType=auth/munge
AuthInfo=socket=$munge/munge.socket.2
CredType=cred/munge
StateSaveLocation=$state/ctld
SlurmdSpoolDir=$state/spool
SlurmctldPidFile=$state/slurmctld.pid
SlurmdPidFile=$state/slurmd.pid
SlurmctldLogFile=$state/slurmctld.log
SlurmdLogFile=$state/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
KillWait=30
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=ci Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF

export SLURM_CONF="$conf"
slurmctld -f "$conf"
slurmd -f "$conf"

for _ in $(seq 1 60); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qx idle; then
        echo "Slurm is up: SLURM_CONF=$conf" >&2
        exit 0
    fi
    sleep 1
done
echo "the Slurm node did not become idle; logs:" >&2
tail -n 20 "$state"/slurmctld.log "$state"/slurmd.log "$munge/munged.log" >&2 || true
sinfo >&2 || true
exit 1
