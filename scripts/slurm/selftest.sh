#!/usr/bin/env bash
# End-to-end test of scripts/slurm on a throw-away single-node SLURM cluster.
#
# Usage: scripts/slurm/selftest.sh [--install] [--keep]
#
#   --install   apt-get install slurm-wlm and munge if a command is missing (else exit 2)
#   --keep      keep the temporary folder (configuration, daemon logs, job logs, outputs)
#
# Everything lives in one temporary folder: a fresh munge key and munged socket, slurm.conf
# (free ports, state and spool under the folder, no accounting daemon, no systemd), the
# experiment and every output. munged (as the munge user), slurmctld and slurmd are started
# here and stopped by pid on exit, success or failure; daemons this script did not start
# are left alone. The cases, on a 24-mission experiment (C ∈ {3,4}, N ∈ {1,2,3}, 4 seeds,
# 100 steps, exhaustive) in 3 shards, each compared with one single-process `castaway sweep`
# (runs.csv, separations.csv, manifest.json, cells/ and the plots byte for byte, the key
# columns of timing.csv):
#   1. array + merge: the merged folder equals the single-process sweep;
#   2. cancel: task 2 is cancelled (scancel) midway, after part of its missions; the merge
#      does not run and submit.sh exits 1; resubmitting index 2 resumes the shard and
#      merges to the same result;
#   3. fail: a bad experiment path fails the tasks; the merge job never runs (cancelled,
#      DependencyNeverSatisfied) and submit.sh exits 1 printing the tasks' logs.
# CASTAWAY names the binary (default: target/release/castaway); CASTAWAY_SELFTEST_SOLVER the
# experiment's solver (default exhaustive; e.g. external-greedy-py, an external planner,
# docs/EXTERNAL-PLANNERS.md). Exit code 0: all passed.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
self="$here/$(basename "${BASH_SOURCE[0]}")"
cd "$repo"

install=0
keep=0
for arg in "$@"; do
    case "$arg" in
        --install) install=1 ;;
        --keep) keep=1 ;;
        -h | --help) sed -n '/^# Usage:/,/^#   --keep/s/^# \{0,1\}//p' "$self"; exit 0 ;;
        *) sed -n '/^# Usage:/,/^#   --keep/s/^# \{0,1\}//p' "$self" >&2; exit 2 ;;
    esac
done

t0=$SECONDS
exec 3>&1 4>&2 # the script's stdout and stderr, even from inside a redirected poll
log() { echo "[selftest $((SECONDS - t0))s] $*"; }
fail() {
    echo "[selftest $((SECONDS - t0))s] FAIL: $*" >&4
    exit 1
}

# Nothing of an enclosing SLURM job or of the user's sbatch defaults may leak in.
while IFS= read -r var; do unset "$var"; done < <(compgen -e | grep -E '^(SLURM|SBATCH|SALLOC|SRUN|SQUEUE|SCONTROL|SINFO)_' || true)

tools=(munged munge unmunge slurmctld slurmd sbatch squeue scontrol scancel sinfo setpriv setsid)
missing_tools() { for t in "${tools[@]}"; do command -v "$t" >/dev/null || echo "$t"; done; }
if [ -n "$(missing_tools)" ]; then
    if [ "$install" -eq 1 ]; then
        log "installing slurm-wlm and munge (missing: $(missing_tools | xargs))"
        DEBIAN_FRONTEND=noninteractive apt-get update -q
        DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends slurm-wlm munge
    fi
    if [ -n "$(missing_tools)" ]; then
        echo "missing commands: $(missing_tools | xargs); install slurm-wlm and munge (or pass --install)" >&2
        exit 2
    fi
fi
id -u munge >/dev/null 2>&1 || { echo "no munge user (it comes with the munge package)" >&2; exit 2; }
[ "$(id -u)" -eq 0 ] || { echo "the throw-away cluster runs its daemons as root: run as root" >&2; exit 2; }
castaway=${CASTAWAY:-$repo/target/release/castaway}
case "$castaway" in /*) ;; *) castaway="$PWD/$castaway" ;; esac
[ -x "$castaway" ] || { echo "castaway binary not found: $castaway (cargo build --release)" >&2; exit 2; }

# ---- daemons: started here, stopped by pid --------------------------------------------
# Each runs in the foreground of its own session (setsid execs it: $! is its pid), so a
# signal to this script's process group (Ctrl-C, a CI timeout) reaches this script, whose
# exit trap cancels the jobs left and then stops slurmd, slurmctld and munged in turn.
declare -A daemon_pid=()
submitter="" # a background submit.sh --wait (case 2)
stop_daemon() { # NAME: TERM, up to 10 s, then KILL
    local pid=${daemon_pid[$1]:-}
    [ -n "$pid" ] || return 0
    if kill -0 "$pid" 2>/dev/null; then
        kill -TERM "$pid" 2>/dev/null || true
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
        if kill -0 "$pid" 2>/dev/null; then
            echo "[selftest] $1 (pid $pid) ignored SIGTERM, killing it"
            kill -KILL "$pid" 2>/dev/null || true
        fi
    fi
    wait "$pid" 2>/dev/null || true
    unset "daemon_pid[$1]"
}
cleanup() {
    local rc=$?
    set +e
    trap - EXIT
    trap '' INT TERM # the cleanup is bounded (at most about a minute): let it finish
    exec 1>&3 2>&4
    if [ -n "$submitter" ] && kill -0 "$submitter" 2>/dev/null; then
        kill "$submitter" 2>/dev/null
        wait "$submitter" 2>/dev/null
    fi
    if [ -n "${daemon_pid[slurmctld]:-}" ] && kill -0 "${daemon_pid[slurmctld]}" 2>/dev/null; then
        # Jobs still in the queue (a failed case) end before slurmd goes, so that no
        # job step outlives the cluster.
        local jobs
        jobs=$(squeue -h -o %A 2>/dev/null | xargs)
        if [ -n "$jobs" ]; then
            echo "[selftest] cancelling jobs left in the queue: $jobs"
            # shellcheck disable=SC2086 # one argument per job id
            scancel $jobs 2>/dev/null
            for _ in $(seq 60); do [ -z "$(squeue -h -o %A 2>/dev/null)" ] && break; sleep 0.5; done
        fi
    fi
    stop_daemon slurmd
    stop_daemon slurmctld
    stop_daemon munged
    if [ "$rc" -ne 0 ]; then
        for f in "$work"/log/*; do
            [ -s "$f" ] || continue
            echo "---- last lines of ${f#"$work"/} ----"
            tail -n 25 "$f"
        done
    fi
    if [ "$keep" -eq 1 ]; then
        echo "[selftest] kept $work"
    else
        rm -rf "$work"
    fi
    echo "[selftest] $([ "$rc" -eq 0 ] && echo PASSED || echo "FAILED (exit $rc)") in $((SECONDS - t0)) s"
    exit "$rc"
}
work="$(mktemp -d "${TMPDIR:-/tmp}/castaway-slurm.XXXXXX")"
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
chmod 755 "$work" # munged, running as the munge user, must reach its folder inside
mkdir -p "$work/etc" "$work/state" "$work/spool" "$work/log" "$work/run" "$work/tmp" "$work/exp" "$work/bin"

wait_for() { # SECONDS WHAT COMMAND...: poll COMMAND every 0.5 s
    local limit=$1 what=$2
    shift 2
    local end=$((SECONDS + limit))
    until "$@" >/dev/null 2>&1; do
        [ "$SECONDS" -lt "$end" ] || fail "$what: not within $limit s"
        sleep 0.5
    done
}
alive() { kill -0 "${daemon_pid[$1]}" 2>/dev/null || fail "$1 exited (see its log below)"; }

# munged as the munge user, with its own key and socket: the socket's folder must be
# reachable by all, the key, log and seed are private.
mdir="$work/munge"
mkdir -m 755 "$mdir"
mkdir -m 700 "$mdir/private"
dd if=/dev/urandom of="$mdir/private/munge.key" bs=1024 count=1 status=none
chmod 400 "$mdir/private/munge.key"
chown -R munge:munge "$mdir"
socket="$mdir/munge.socket"
setsid setpriv --reuid=munge --regid=munge --init-groups \
    munged --foreground --key-file="$mdir/private/munge.key" --socket="$socket" \
    --pid-file="$mdir/munged.pid" --log-file="$mdir/private/munged.log" \
    --seed-file="$mdir/private/munged.seed" >"$work/log/munged.out" 2>&1 &
daemon_pid[munged]=$!
munge_ok() { alive munged; munge -n -S "$socket" | unmunge -S "$socket"; }
wait_for 15 "munged answering on its socket" munge_ok
log "munged up (pid ${daemon_pid[munged]})"

# Two free TCP ports for slurmctld and slurmd.
port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
port=${CASTAWAY_SLURM_PORT:-16817}
for _ in $(seq 100); do
    port_free "$port" && port_free $((port + 1)) && break
    port=$((port + 2))
done
if ! port_free "$port" || ! port_free $((port + 1)); then
    fail "no free port pair from ${CASTAWAY_SLURM_PORT:-16817}"
fi

node="$(hostname -s)"
export SLURM_CONF="$work/etc/slurm.conf"
: >"$work/etc/plugstack.conf"
cat >"$SLURM_CONF" <<EOF
# Throw-away single-node cluster of scripts/slurm/selftest.sh.
ClusterName=castaway-selftest
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$socket
CredType=cred/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/run/slurmctld.pid
SlurmdPidFile=$work/run/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
TmpFS=$work/tmp
PlugStackConfig=$work/etc/plugstack.conf
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
SchedulerParameters=sched_interval=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SlurmdParameters=config_overrides
ReturnToService=2
KillWait=3
MinJobAge=600
InactiveLimit=0
MailProg=/bin/true
NodeName=$node NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=selftest Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF

setsid slurmctld -D -c -f "$SLURM_CONF" >"$work/log/slurmctld.out" 2>&1 &
daemon_pid[slurmctld]=$!
ctld_up() { alive slurmctld; scontrol ping | grep -q 'is UP'; }
wait_for 30 "slurmctld answering" ctld_up
log "slurmctld up (pid ${daemon_pid[slurmctld]}, port $port)"
setsid slurmd -D -f "$SLURM_CONF" -N "$node" >"$work/log/slurmd.out" 2>&1 &
daemon_pid[slurmd]=$!
node_idle() { alive slurmd; [ "$(sinfo -h -N -n "$node" -o %t)" = idle ]; }
wait_for 30 "node $node idle" node_idle
log "slurmd up (pid ${daemon_pid[slurmd]}, port $((port + 1))), node $node idle"

# ---- the experiment and its single-process reference -----------------------------------
cp experiments/paper-base.toml "$work/exp/"
exp="$work/exp/slurm-selftest.toml"
cat >"$exp" <<EOF
name = "slurm-selftest"
description = "The SLURM selftest: 24 missions in 3 shards."
scenario = "paper-base.toml"
solver = "${CASTAWAY_SELFTEST_SOLVER:-exhaustive}"
master_seed = 2025
seeds = 4
steps = 100

[grid]
castaways = [3, 4]
agents = [1, 2, 3]
EOF
missions=24
shards=3
"$castaway" sweep "$exp" --jobs 1 --out "$work/reference" >"$work/log/reference.out" 2>&1 ||
    fail "single-process sweep: $(cat "$work/log/reference.out")"
[ "$(($(wc -l <"$work/reference/runs.csv") - 1))" -eq "$missions" ] || fail "reference has not $missions rows"
log "reference: single-process sweep of $missions missions"

timing_keys() { # the columns of timing.csv before the wall-clock figures
    awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "solve_min_us") n = i - 1; if (!n) exit 1 }
             { line = $1; for (i = 2; i <= n; i++) line = line FS $i; print line }' "$1"
}
same_as_reference() { # DIR
    local dir=$1 bad=()
    for f in runs.csv separations.csv manifest.json covariance.svg separation.svg; do
        cmp -s "$work/reference/$f" "$dir/$f" || bad+=("$f")
    done
    diff -r "$work/reference/cells" "$dir/cells" >/dev/null 2>&1 || bad+=(cells/)
    cmp -s <(timing_keys "$work/reference/timing.csv") <(timing_keys "$dir/timing.csv") ||
        bad+=("timing.csv keys")
    [ "${#bad[@]}" -eq 0 ] || fail "$dir differs from the single-process sweep: ${bad[*]}"
}
job_field() { # JOB FIELD → value from scontrol show job
    { scontrol show job -o "$1" || true; } | head -1 | tr ' ' '\n' | sed -n "s/^$2=//p"
}
job_id() { # WHICH LOG → the array or merge job id printed by submit.sh
    sed -n "s/^castaway-slurm: $1 job \([0-9]*\):.*/\1/p" "$2" | head -1
}
show() { sed 's/^/    > /' "$1"; }

# ---- case 1: the array and the merge ---------------------------------------------------
c0=$SECONDS
log "case 1: array of $shards tasks + merge"
out1="$work/case1"
CASTAWAY="$castaway" "$here/submit.sh" --wait --timeout 180 "$exp" "$shards" "$out1" >"$work/case1.log" 2>&1 ||
    { show "$work/case1.log"; fail "case 1: submit.sh --wait exited non-zero"; }
show "$work/case1.log"
for i in $(seq "$shards"); do
    ls "$out1/logs/array-"*"_$i.out" >/dev/null 2>&1 || fail "case 1: no log of task $i"
done
ls "$out1/logs/merge-"*.out >/dev/null 2>&1 || fail "case 1: no log of the merge"
same_as_reference "$out1/merged"
log "case 1 PASSED in $((SECONDS - c0)) s: merged folder = single-process sweep"

# ---- case 2: one task cancelled midway, resubmitted ------------------------------------
c0=$SECONDS
log "case 2: task 2 cancelled midway, then resubmitted"
out2="$work/case2"
flag="$work/case2-task2-paused"
# A stand-in for the binary: shard 2's first run does the missions of C = 3, then waits
# to be cancelled; every other run is the real binary.
{
    echo '#!/usr/bin/env bash'
    printf 'real=%q\nflag=%q\n' "$castaway" "$flag"
    cat <<'EOF'
set -euo pipefail
if [[ " $* " == *" --shard 2/3 "* ]] && [ ! -e "$flag" ]; then
    "$real" "$@" --castaways 3
    touch "$flag"
    exec sleep 600
fi
exec "$real" "$@"
EOF
} >"$work/bin/castaway-pausing"
chmod +x "$work/bin/castaway-pausing"
CASTAWAY="$work/bin/castaway-pausing" "$here/submit.sh" --wait --timeout 180 "$exp" "$shards" "$out2" \
    >"$work/case2a.log" 2>&1 &
submitter=$!
paused() { kill -0 "$submitter" && [ -e "$flag" ]; }
wait_for 90 "case 2: task 2 running its first part" paused
array=$(job_id array "$work/case2a.log")
merge=$(job_id merge "$work/case2a.log")
state=$(job_field "${array}_2" JobState)
[ "$state" = RUNNING ] || fail "case 2: task ${array}_2 is $state, not RUNNING"
partial=$(($(wc -l <"$out2/shard-2/runs.csv") - 1))
log "task ${array}_2 RUNNING with $partial of its missions written: scancel ${array}_2"
scancel "${array}_2"
rc=0
wait "$submitter" || rc=$?
submitter=""
show "$work/case2a.log"
[ "$rc" -eq 1 ] || fail "case 2: submit.sh --wait exited $rc, expected 1"
grep -q "task 2 (job ${array}_2) FAILED, state CANCELLED" "$work/case2a.log" ||
    fail "case 2: submit.sh did not report task 2 as cancelled"
grep -q "merge job $merge did not run" "$work/case2a.log" || fail "case 2: submit.sh did not report the merge as not run"
[ ! -e "$out2/merged" ] || fail "case 2: the merge ran although task 2 was cancelled"
for i in 1 3; do
    [ -f "$out2/status/shard-$i.ok" ] || fail "case 2: task $i did not succeed"
done
CASTAWAY="$castaway" "$here/submit.sh" --wait --timeout 180 --only 2 "$exp" "$shards" "$out2" >"$work/case2b.log" 2>&1 ||
    { show "$work/case2b.log"; fail "case 2: the resubmission of task 2 failed"; }
show "$work/case2b.log"
array2=$(job_id array "$work/case2b.log")
grep -q "skipped $partial already present" "$out2/logs/array-${array2}_2.out" ||
    fail "case 2: the resubmitted task did not resume from the $partial missions present"
same_as_reference "$out2/merged"
log "case 2 PASSED in $((SECONDS - c0)) s: cancel → merge not run, exit 1; resubmitted task resumed ($partial missions kept) and merged = single-process sweep"

# ---- case 3: failing tasks, the merge never runs ---------------------------------------
c0=$SECONDS
log "case 3: a bad experiment path"
out3="$work/case3"
rc=0
CASTAWAY="$castaway" "$here/submit.sh" --wait --timeout 120 "$work/exp/no-such-experiment.toml" "$shards" "$out3" \
    >"$work/case3.log" 2>&1 || rc=$?
show "$work/case3.log"
[ "$rc" -eq 1 ] || fail "case 3: submit.sh --wait exited $rc, expected 1"
array=$(job_id array "$work/case3.log")
merge=$(job_id merge "$work/case3.log")
grep -q "task 1 (job ${array}_1) FAILED, state FAILED" "$work/case3.log" || fail "case 3: task 1 not reported as failed"
grep -q "no-such-experiment.toml" "$work/case3.log" || fail "case 3: the failed task's log (castaway's message) was not printed"
mstate=$(job_field "$merge" JobState)
mreason=$(job_field "$merge" Reason)
log "merge job $merge: JobState=$mstate Reason=$mreason"
[ "$mstate" = CANCELLED ] || fail "case 3: merge job $merge is $mstate, expected CANCELLED"
[ "$mreason" = DependencyNeverSatisfied ] || fail "case 3: merge job $merge reason $mreason"
if [ -e "$out3/merged" ] || ls "$out3/logs/merge-"*.out >/dev/null 2>&1; then
    fail "case 3: the merge job ran"
fi
log "case 3 PASSED in $((SECONDS - c0)) s: tasks failed, merge never ran (CANCELLED, DependencyNeverSatisfied), exit 1 with the logs"

log "all 3 cases passed"
