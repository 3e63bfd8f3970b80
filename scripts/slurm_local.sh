#!/usr/bin/env bash
# A throwaway single-node Slurm cluster on this machine, for tests and trying out hydra/launcher=slurm.
#
#   bash scripts/slurm_local.sh install        # apt-get install slurm-wlm munge, if missing (root)
#   D=$(bash scripts/slurm_local.sh start)     # install if missing, start munged + slurmctld + slurmd under D
#   export SLURM_CONF=$D/slurm.conf            # then sinfo / sbatch / train.py -m ... hydra/launcher=slurm
#   bash scripts/slurm_local.sh stop "$D"      # cancel its jobs, stop exactly the daemons it started
#
# Everything lives in one temporary folder D (config, munge key and socket, state, spool, logs, pid files):
# nothing under /etc is written, a system munged or Slurm is not touched, and `stop` ends only the processes
# whose pid files are in D (after checking that each one's command line names D), never by name.
# The daemons run as root (Debian's slurm-wlm 22.05 as packaged), one partition `debug` with this machine's
# cores. Requeued jobs may start again after 5 s (AuthInfo cred_expire=5, Slurm's minimum; default 120 s)
# and the schedulers run every second, so a requeue takes seconds instead of minutes
# (SLURM_LOCAL_FAST_REQUEUE=0 start: Slurm's defaults for both).
# `start` prints D on stdout (progress on stderr) and exits non-zero if the cluster does not come up.
set -euo pipefail

log() { echo "slurm_local: $*" >&2; }

have_packages() { command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null \
                  && command -v sbatch >/dev/null; }

install() {
    if have_packages; then return 0; fi
    if [ "$(id -u)" != 0 ]; then log "slurm-wlm/munge are not installed and this is not root: cannot install"; return 3; fi
    if ! command -v apt-get >/dev/null; then log "slurm-wlm/munge are not installed and there is no apt-get"; return 3; fi
    log "installing slurm-wlm and munge with apt-get"
    export DEBIAN_FRONTEND=noninteractive
    if ! { apt-get update -qq && apt-get install -y -qq --no-install-recommends slurm-wlm munge; } >&2; then
        log "apt-get could not install slurm-wlm and munge"; return 3
    fi
    have_packages || { log "slurm-wlm/munge installed but slurmctld/slurmd/munged/sbatch not on PATH"; return 3; }
}

free_port() {  # a TCP port on 127.0.0.1 that nothing listens on
    local p
    for _ in $(seq 200); do
        p=$((20000 + RANDOM % 30000))
        if ! (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then echo "$p"; return 0; fi
    done
    log "no free port found"; return 1
}

# pid from a pid file, only if that process is alive and its command line names folder $2
our_pid() {
    local file=$1 dir=$2 pid
    [ -s "$file" ] || return 1
    pid=$(tr -dc '0-9' <"$file")
    [ -n "$pid" ] && [ -r "/proc/$pid/cmdline" ] || return 1
    tr '\0' ' ' <"/proc/$pid/cmdline" | grep -qF -- "$dir" || return 1
    echo "$pid"
}

wait_gone() {  # wait up to $2 seconds for pid $1 to exit
    local pid=$1 t=${2:-10}
    for _ in $(seq $((t * 10))); do [ -d "/proc/$pid" ] || return 0; sleep 0.1; done
    return 1
}

# No accounting (no slurmdbd), so the real sacct fails. submitit polls `sacct -o JobID,State,NodeList
# --parsable2 -j <id> ...` for the state of its jobs; without an answer a job that died without writing its
# result (e.g. exit 2 on a bad configuration) stays "UNKNOWN" and the launcher waits for ever. $D/bin/sacct
# answers exactly that query from `scontrol show job` (slurmctld keeps ended jobs for MinJobAge); put $D/bin
# first on PATH to use it. Any other sacct query is refused.
write_sacct() {
    mkdir -p "$1/bin"
    cat >"$1/bin/sacct" <<'PY'
#!/usr/bin/env python3
"""sacct stand-in of scripts/slurm_local.sh: `sacct -o JobID,State,NodeList --parsable2 -j ID ...` only."""
import re, subprocess, sys

args, ids, i = sys.argv[1:], [], 0
fields = None
while i < len(args):
    a = args[i]
    if a in ("-j", "--jobs"):
        ids += args[i + 1].split(","); i += 2
    elif a.startswith("--jobs="):
        ids += a.split("=", 1)[1].split(","); i += 1
    elif a in ("-o", "--format"):
        fields = args[i + 1]; i += 2
    elif a in ("--parsable2", "-P", "-X", "--allocations", "-n", "--noheader"):
        i += 1
    else:
        sys.exit(f"sacct (slurm_local stand-in): unsupported argument {a!r}")
if fields != "JobID,State,NodeList":
    sys.exit(f"sacct (slurm_local stand-in): only -o JobID,State,NodeList is supported, got {fields!r}")
print("JobID|State|NodeList")
for jid in ids:
    out = subprocess.run(["scontrol", "show", "job", "-o", jid.split("_")[0]], capture_output=True, text=True)
    for line in out.stdout.splitlines():
        kv = dict(m.groups() for m in re.finditer(r"(\w+)=(\S*)", line))
        if "JobState" not in kv:
            continue
        task = kv.get("ArrayTaskId", "")
        if task:
            task = task.split("%")[0]
            name = f"{kv['ArrayJobId']}_[{task}]" if re.search(r"[-,]", task) else f"{kv['ArrayJobId']}_{task}"
        else:
            name = kv["JobId"]
        node = kv.get("NodeList", "")
        print(f"{name}|{kv['JobState']}|{'' if node == '(null)' else node}")
PY
    chmod 755 "$1/bin/sacct"
}

start() {
    install
    # the daemons run as root here (SlurmUser=root, jobs run as their submitter); a user cluster would need
    # another SlurmUser and writable spool/state folders, which this script does not set up
    if [ "$(id -u)" != 0 ]; then log "a local Slurm cluster needs root (slurmctld/slurmd run as SlurmUser=root)"; return 3; fi
    local D=${1:-}
    if [ -z "$D" ]; then D=$(mktemp -d /tmp/slurm_local.XXXXXX); fi
    D=$(cd "$D" && pwd)
    mkdir -p "$D/state" "$D/spool" "$D/log" "$D/munge"
    local H CPUS MEM CTLD_PORT SLURMD_PORT
    H=$(hostname -s)
    CPUS=${SLURM_LOCAL_CPUS:-$(nproc)}
    MEM=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)
    CTLD_PORT=$(free_port); SLURMD_PORT=$(free_port)
    local FAST_AUTH=",cred_expire=5" FAST_SCHED="SchedulerParameters=sched_interval=1,bf_interval=1"
    if [ "${SLURM_LOCAL_FAST_REQUEUE:-1}" = 0 ]; then FAST_AUTH=""; FAST_SCHED="# Slurm's default scheduler intervals"; fi
    [ "$CTLD_PORT" != "$SLURMD_PORT" ] || SLURMD_PORT=$((CTLD_PORT + 1))

    # munge: a private key, socket, pid and log in D (the daemon runs as root; --force accepts that)
    dd if=/dev/urandom of="$D/munge/munge.key" bs=1024 count=1 status=none
    chmod 700 "$D/munge"; chmod 400 "$D/munge/munge.key"
    munged --force --socket="$D/munge/munge.socket" --key-file="$D/munge/munge.key" \
        --pid-file="$D/munged.pid" --log-file="$D/log/munged.log" --seed-file="$D/munge/munged.seed" >&2
    for _ in $(seq 50); do [ -S "$D/munge/munge.socket" ] && break; sleep 0.1; done
    [ -S "$D/munge/munge.socket" ] || { log "munged did not start; see $D/log/munged.log"; return 1; }

    cat >"$D/slurm.conf" <<EOF
# written by scripts/slurm_local.sh: a single-node test cluster; everything under $D
ClusterName=local
SlurmctldHost=$H(127.0.0.1)
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# the private munge socket; cred_expire is also how long a requeued job waits before it may start again
AuthInfo=socket=$D/munge/munge.socket$FAST_AUTH
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
$FAST_SCHED
ReturnToService=2
MpiDefault=none
MailProg=/bin/true
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
KillWait=30
# jobs are not requeueable unless they ask (sbatch --requeue), the stricter of the two usual site defaults
JobRequeue=0
MinJobAge=3600
NodeName=$H NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=$H Default=YES MaxTime=INFINITE State=UP
EOF
    write_sacct "$D"
    export SLURM_CONF="$D/slurm.conf"
    slurmctld -f "$SLURM_CONF" >&2
    slurmd -f "$SLURM_CONF" >&2
    local state=""
    for _ in $(seq 100); do
        state=$(sinfo -h -o %t 2>/dev/null || true)
        case "$state" in idle*|mix*|alloc*) break ;; esac
        sleep 0.2
    done
    case "$state" in
        idle*|mix*|alloc*) log "up: $(sinfo -h -o '%P %a %D %t %C' | head -1) (Slurm $(sinfo -V | awk '{print $2}')); SLURM_CONF=$SLURM_CONF" ;;
        *) log "the node did not come up (state '${state}'); logs in $D/log"; stop "$D"; return 1 ;;
    esac
    echo "$D"
}

stop() {
    local D=${1:?usage: slurm_local.sh stop <folder printed by start>}
    D=$(cd "$D" && pwd)
    [ -f "$D/slurm.conf" ] || { log "$D holds no slurm.conf of slurm_local.sh"; return 1; }
    export SLURM_CONF="$D/slurm.conf"
    local ctld
    if ctld=$(our_pid "$D/slurmctld.pid" "$D"); then
        # end the jobs first, so that no job step outlives its slurmd
        scancel --full --quiet --user=root 2>/dev/null || true
        for _ in $(seq 100); do [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break; sleep 0.2; done
    fi
    local name pid
    for name in slurmd slurmctld munged; do
        if pid=$(our_pid "$D/$name.pid" "$D"); then
            kill -TERM "$pid" 2>/dev/null || true
            wait_gone "$pid" 15 || { log "$name ($pid) ignored SIGTERM; SIGKILL"; kill -KILL "$pid" 2>/dev/null || true; wait_gone "$pid" 5 || true; }
        fi
    done
    log "stopped the cluster in $D"
}

case "${1:-}" in
    install) install ;;
    start) start "${2:-}" ;;
    stop) stop "${2:-}" ;;
    *) echo "usage: $0 install | start [folder] | stop <folder>" >&2; exit 2 ;;
esac
