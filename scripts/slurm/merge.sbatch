#!/bin/bash
# The merge job of the sharded sweep: `castaway merge OUT/shard-1 … OUT/shard-SHARDS --out
# OUT/merged`, once every shard's marker OUT/status/shard-I.ok is present (array.sbatch
# writes it when its task succeeds). On success it writes OUT/status/merge.ok.
#
#   sbatch --dependency=afterok:ARRAY_JOB_ID --kill-on-invalid-dep=yes \
#       --output=OUT/logs/merge-%j.out scripts/slurm/merge.sbatch SHARDS OUT
#
# The job runs in the submission directory; CASTAWAY names the binary
# (default: ./target/release/castaway).
#SBATCH --job-name=castaway-merge
#SBATCH --cpus-per-task=1
set -euo pipefail

if [ "$#" -ne 2 ]; then
    echo "usage: sbatch --dependency=afterok:ARRAY_JOB_ID merge.sbatch SHARDS OUT" >&2
    exit 2
fi
shards=$1
out=$2
castaway=${CASTAWAY:-./target/release/castaway}
case "$shards" in '' | *[!0-9]*) echo "SHARDS must be a positive integer, got '$shards'" >&2; exit 2 ;; esac

marker="$out/status/merge.ok"
mkdir -p "$out/status"
rm -f "$marker"

echo "castaway-slurm: merge of $shards shards, job ${SLURM_JOB_ID:-?} on $(hostname), $(date -u '+%F %T') UTC"
dirs=()
missing=()
for ((i = 1; i <= shards; i++)); do
    dirs+=("$out/shard-$i")
    [ -f "$out/status/shard-$i.ok" ] || missing+=("$i")
done
if [ "${#missing[@]}" -gt 0 ]; then
    echo "castaway-slurm: shards not completed: ${missing[*]} (no $out/status/shard-I.ok); resubmit them first" >&2
    exit 1
fi
cmd=("$castaway" merge "${dirs[@]}" --out "$out/merged")
echo "castaway-slurm: ${cmd[*]}"
"${cmd[@]}"
echo "merge of $shards shards done $(date -u '+%F %T') UTC" > "$marker.tmp"
mv "$marker.tmp" "$marker"
echo "castaway-slurm: merge done, $(date -u '+%F %T') UTC"
