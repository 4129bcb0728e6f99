#!/usr/bin/env bash
# Submits a sharded `castaway sweep` to SLURM: a job array of SHARDS tasks
# (array.sbatch, task I runs `--shard I/SHARDS` into OUT/shard-I) and one merge job
# (merge.sbatch, `castaway merge` into OUT/merged) that starts only if every task of
# the array succeeded (--dependency=afterok, --kill-on-invalid-dep=yes).
#
# Usage: scripts/slurm/submit.sh [OPTIONS] EXPERIMENT SHARDS OUT [-- SBATCH_OPTION...]
#
#   --only LIST     submit only these array indices (e.g. 2 or 2,5-7), default 1-SHARDS;
#                   resumes a partly failed array: a task continues from the rows in its folder
#   --cpus C        CPUs (castaway worker threads) per task, default 1
#   --wait          wait until the array and the merge have finished; exit 0 if the merge
#                   succeeded, else print the log of every failed task and exit 1
#   --timeout S     with --wait: give up (exit 1) after S seconds, default 0 = never
#   -- OPTIONS      further sbatch options for both jobs (--partition, --time, --account, ...)
#
# Logs: OUT/logs/array-<array job>_<index>.out and OUT/logs/merge-<merge job>.out.
# Markers: OUT/status/shard-I.ok and OUT/status/merge.ok, written on success.
# Jobs run in the current directory; CASTAWAY names the binary
# (default: target/release/castaway of this repository).
# Exit codes: 0 submitted (or, with --wait, merged), 1 a job failed, 2 bad usage.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"

usage() { # [EXIT CODE]
    sed -n '/^# Usage:/,/^# Exit codes:/s/^# \{0,1\}//p' "${BASH_SOURCE[0]}" >&2
    exit "${1:-2}"
}
say() { echo "castaway-slurm: $*"; }
# value OPTION ARGC [VALUE]: the value of an option, or usage error (exit 2) when it is missing.
value() {
    if [ "$2" -lt 2 ] || [ -z "${3-}" ] || [ "${3#-}" != "$3" ]; then
        echo "$1 needs a value" >&2
        usage 2
    fi
    printf '%s' "$3"
}

only=""
cpus=1
wait=0
timeout=0
positional=()
extra=()
while [ "$#" -gt 0 ]; do
    case "$1" in
        --only) only=$(value --only "$#" "${2-}") || exit 2; shift 2 ;;
        --cpus) cpus=$(value --cpus "$#" "${2-}") || exit 2; shift 2 ;;
        --wait) wait=1; shift ;;
        --timeout) timeout=$(value --timeout "$#" "${2-}") || exit 2; shift 2 ;;
        -h | --help) usage 0 ;;
        --) shift; extra=("$@"); break ;;
        -*) echo "unknown option $1" >&2; usage ;;
        *) positional+=("$1"); shift ;;
    esac
done
[ "${#positional[@]}" -eq 3 ] || usage
experiment=${positional[0]}
shards=${positional[1]}
out=${positional[2]}
is_count() { case "$1" in '' | *[!0-9]*) return 1 ;; *) [ "$1" -ge "$2" ] ;; esac }
is_count "$shards" 1 || { echo "SHARDS must be a positive integer, got '$shards'" >&2; exit 2; }
is_count "$cpus" 1 || { echo "--cpus must be a positive integer, got '$cpus'" >&2; exit 2; }
is_count "$timeout" 0 || { echo "--timeout must be a number of seconds, got '$timeout'" >&2; exit 2; }

# The array indices of --only (default all), checked against 1..SHARDS.
only=${only:-1-$shards}
indices=()
IFS=, read -r -a parts <<<"$only"
for part in "${parts[@]}"; do
    lo=${part%-*}
    hi=${part#*-}
    if ! is_count "$lo" 1 || ! is_count "$hi" "$lo" || [ "$hi" -gt "$shards" ]; then
        echo "--only: '$part' is not an index or range within 1-$shards" >&2
        exit 2
    fi
    for ((i = lo; i <= hi; i++)); do indices+=("$i"); done
done

castaway=${CASTAWAY:-$repo/target/release/castaway}
case "$castaway" in /*) ;; *) castaway="$PWD/$castaway" ;; esac
if [ ! -x "$castaway" ]; then
    echo "castaway binary not found: $castaway (build it with cargo build --release, or set CASTAWAY)" >&2
    exit 2
fi

for tool in sbatch squeue scontrol scancel; do
    command -v "$tool" >/dev/null || { echo "$tool not found: submit from a SLURM login node" >&2; exit 2; }
done

mkdir -p "$out/logs" "$out/status"
out="$(cd "$out" && pwd)"
rm -f "$out/status/merge.ok"
for i in "${indices[@]}"; do rm -f "$out/status/shard-$i.ok"; done

name="castaway-$(basename "$experiment" .toml)"
array=$(sbatch --parsable --array="$only" --job-name="$name" --cpus-per-task="$cpus" \
    --output="$out/logs/array-%A_%a.out" --export="ALL,CASTAWAY=$castaway" "${extra[@]}" \
    "$here/array.sbatch" "$experiment" "$shards" "$out")
array=${array%%;*}
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes \
    --job-name="$name-merge" --output="$out/logs/merge-%j.out" \
    --export="ALL,CASTAWAY=$castaway" "${extra[@]}" \
    "$here/merge.sbatch" "$shards" "$out")
merge=${merge%%;*}
say "array job $array: tasks $only of $shards, logs $out/logs/array-${array}_<index>.out"
say "merge job $merge: after afterok:$array, log $out/logs/merge-$merge.out"
[ "$wait" -eq 1 ] || exit 0

# --wait: poll the queue until neither job has a task left that can still run.
job_state() { # JOBID → JobState, or "unknown" once slurmctld has forgotten the job
    scontrol show job -o "$1" 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | head -1 | grep . || echo unknown
}
start=$SECONDS
errors=0
while :; do
    if ! queue=$(squeue -h -o '%F|%i|%T|%r' 2>&1); then
        errors=$((errors + 1))
        [ "$errors" -lt 10 ] || { echo "squeue keeps failing: $queue" >&2; exit 1; }
        sleep 3
        continue
    fi
    errors=0
    active=$(awk -F'|' -v a="$array" -v m="$merge" \
        '($1 == a || $1 == m) && !($4 ~ /DependencyNeverSatisfied/) { n++ } END { print n + 0 }' <<<"$queue")
    [ "$active" -gt 0 ] || break
    if [ "$timeout" -gt 0 ] && [ $((SECONDS - start)) -ge "$timeout" ]; then
        echo "castaway-slurm: still $active job(s) pending or running after ${timeout} s; jobs $array and $merge left in the queue" >&2
        exit 1
    fi
    sleep 2
done

failed=()
for i in "${indices[@]}"; do
    [ -f "$out/status/shard-$i.ok" ] || failed+=("$i")
done
if [ -f "$out/status/merge.ok" ] && [ "${#failed[@]}" -eq 0 ]; then
    say "array job $array and merge job $merge succeeded in $((SECONDS - start)) s: $out/merged"
    exit 0
fi

for i in "${failed[@]}"; do
    log="$out/logs/array-${array}_$i.out"
    say "task $i (job ${array}_$i) FAILED, state $(job_state "${array}_$i"); its log $log:"
    if [ -f "$log" ]; then sed 's/^/    | /' "$log"; else echo "    (no log: the task never started)"; fi
done
mstate=$(job_state "$merge")
if [ "$mstate" = PENDING ]; then
    # Without --kill-on-invalid-dep support the merge would wait forever.
    scancel "$merge" || true
    mstate="PENDING, cancelled now"
fi
mlog="$out/logs/merge-$merge.out"
if [ -f "$mlog" ]; then
    say "merge job $merge ran and FAILED, state $mstate; its log $mlog:"
    sed 's/^/    | /' "$mlog"
else
    say "merge job $merge did not run (afterok:$array not satisfied), state $mstate"
fi
if [ "${#failed[@]}" -gt 0 ]; then
    list=$(IFS=,; echo "${failed[*]}")
    say "after fixing the cause, resume with: ${BASH_SOURCE[0]} --only $list $experiment $shards $out"
fi
exit 1
