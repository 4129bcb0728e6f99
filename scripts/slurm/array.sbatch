#!/bin/bash
# One task of the sharded sweep: `castaway sweep EXPERIMENT --shard I/SHARDS` into
# OUT/shard-I, I = SLURM_ARRAY_TASK_ID. On success it writes the marker OUT/status/shard-I.ok,
# which the merge job (merge.sbatch) requires for every shard.
#
#   sbatch --array=1-SHARDS --output=OUT/logs/array-%A_%a.out \
#       scripts/slurm/array.sbatch EXPERIMENT SHARDS OUT
#
# scripts/slurm/submit.sh submits it together with the merge job. The task runs in the
# submission directory; CASTAWAY names the binary (default: ./target/release/castaway).
# A resubmitted task resumes from the rows already in its folder.
#SBATCH --job-name=castaway-sweep
#SBATCH --cpus-per-task=1
#SBATCH --requeue
set -euo pipefail

if [ "$#" -ne 3 ]; then
    echo "usage: sbatch --array=1-SHARDS array.sbatch EXPERIMENT SHARDS OUT" >&2
    exit 2
fi
experiment=$1
shards=$2
out=$3
castaway=${CASTAWAY:-./target/release/castaway}
task=${SLURM_ARRAY_TASK_ID:?not an array task: submit with sbatch --array=1-SHARDS}

case "$shards" in '' | *[!0-9]*) echo "SHARDS must be a positive integer, got '$shards'" >&2; exit 2 ;; esac
if [ "$task" -lt 1 ] || [ "$task" -gt "$shards" ]; then
    echo "array index $task is outside 1..$shards" >&2
    exit 2
fi

marker="$out/status/shard-$task.ok"
mkdir -p "$out/status"
rm -f "$marker"

echo "castaway-slurm: task $task/$shards, job ${SLURM_ARRAY_JOB_ID:-?}_$task (${SLURM_JOB_ID:-?}) on $(hostname), $(date -u '+%F %T') UTC"
cmd=("$castaway" sweep "$experiment" --shard "$task/$shards" --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "$out/shard-$task")
echo "castaway-slurm: ${cmd[*]}"
status=0
srun --ntasks=1 "${cmd[@]}" || status=$?
if [ "$status" -ne 0 ]; then
    echo "castaway-slurm: task $task/$shards FAILED with exit code $status"
    exit "$status"
fi
echo "task $task/$shards done $(date -u '+%F %T') UTC" > "$marker.tmp"
mv "$marker.tmp" "$marker"
echo "castaway-slurm: task $task/$shards done, $(date -u '+%F %T') UTC"
