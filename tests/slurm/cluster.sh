#!/bin/sh
# A one-node Slurm cluster on this machine, for the tests and for trying
# `hil campaign --slurm` by hand: munged, slurmctld and slurmd, everything (keys,
# sockets, state, logs, slurm.conf) under DIR, on free ports, so that it touches
# nothing of the system's and two of them (two worktrees' tests) can run at once.
#
#   sh tests/slurm/cluster.sh start DIR    start it; prints  SLURM_CONF=DIR/slurm.conf
#   sh tests/slurm/cluster.sh stop DIR     stop the daemons it started (their pid files)
#
# Then: SLURM_CONF=DIR/slurm.conf hil campaign X.ini --slurm
# Needs root (slurmd starts jobs as their user) and Debian's slurm-wlm and munge.
set -eu

cmd=${1:-}
dir=${2:-}
[ -n "$cmd" ] && [ -n "$dir" ] || {
    echo "usage: cluster.sh start|stop DIR" >&2
    exit 2
}

stop() {
    # Only the daemons this script started, by the pids they wrote.
    for name in slurmd slurmctld munged; do
        f="$dir/run/$name.pid"
        [ -f "$f" ] || continue
        pid=$(cat "$f" 2>/dev/null || true)
        [ -n "$pid" ] && kill "$pid" 2>/dev/null || true
        i=0
        while [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null && [ $i -lt 50 ]; do
            sleep 0.1
            i=$((i + 1))
        done
        [ -n "$pid" ] && kill -9 "$pid" 2>/dev/null || true
        rm -f "$f"
    done
}

if [ "$cmd" = stop ]; then
    stop
    exit 0
fi
[ "$cmd" = start ] || {
    echo "cluster.sh: unknown command $cmd (start or stop)" >&2
    exit 2
}

for t in munged mungekey slurmctld slurmd sbatch squeue; do
    command -v "$t" >/dev/null 2>&1 || PATH=$PATH:/usr/sbin:/sbin
    command -v "$t" >/dev/null 2>&1 || {
        echo "cluster.sh: $t not found (Debian packages slurm-wlm munge)" >&2
        exit 1
    }
done
[ "$(id -u)" -eq 0 ] || {
    echo "cluster.sh: needs root (slurmd launches jobs as their user)" >&2
    exit 1
}

[ -d "$dir" ] && stop
rm -rf "$dir"
mkdir -p "$dir/munge" "$dir/run" "$dir/state" "$dir/spool" "$dir/log"
dir=$(cd "$dir" && pwd)
# munged: the key readable by its owner only; the socket's directory open to all.
chmod 700 "$dir/munge"
chmod 755 "$dir/run"
mungekey -c -k "$dir/munge/munge.key" >/dev/null
munged --socket="$dir/run/munge.sock" --key-file="$dir/munge/munge.key" \
    --log-file="$dir/log/munged.log" --pid-file="$dir/run/munged.pid" \
    --seed-file="$dir/munge/munged.seed" || {
    echo "cluster.sh: munged did not start:" >&2
    tail -5 "$dir/log/munged.log" >&2
    exit 1
}

# Two free TCP ports next to each other (ss from iproute2).
port_free() {
    ! ss -Htan 2>/dev/null | awk '{print $4}' | grep -q ":$1\$"
}
base=$((20000 + $$ % 20000))
n=0
while ! { port_free $base && port_free $((base + 1)); }; do
    base=$((base + 2))
    n=$((n + 1))
    [ $n -lt 200 ] || {
        echo "cluster.sh: no free ports" >&2
        exit 1
    }
done

host=$(hostname -s)
cpus=$(nproc)
cat >"$dir/slurm.conf" <<EOF
# One-node cluster written by tests/slurm/cluster.sh.
ClusterName=hil$$
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$base
SlurmdPort=$((base + 1))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/run/munge.sock
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/run/slurmctld.pid
SlurmdPidFile=$dir/run/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
# scancel: SIGTERM, then SIGKILL after 5 s (a campaign task stops its cases in ~1 s).
KillWait=5
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$dir/slurm.conf"
slurmctld || {
    echo "cluster.sh: slurmctld did not start:" >&2
    tail -5 "$dir/log/slurmctld.log" >&2
    stop
    exit 1
}
slurmd || {
    echo "cluster.sh: slurmd did not start:" >&2
    tail -5 "$dir/log/slurmd.log" >&2
    stop
    exit 1
}
# Ready when the node is idle.
i=0
until [ "$(sinfo -h -o %T 2>/dev/null | head -1)" = idle ]; do
    i=$((i + 1))
    [ $i -lt 150 ] || {
        echo "cluster.sh: the node did not become idle in 30 s:" >&2
        sinfo >&2 || true
        tail -5 "$dir/log/slurmctld.log" "$dir/log/slurmd.log" >&2
        stop
        exit 1
    }
    sleep 0.2
done
echo "SLURM_CONF=$dir/slurm.conf"
