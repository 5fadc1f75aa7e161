#!/bin/bash
# Merges the N shards of a sweep (docs/sweeps.md) into OUT/merged: records, summary, confidence
# intervals, figures. Submit it to run once every array task has ended, whatever its state:
#   sbatch --dependency=afterany:ARRAY_JOB scripts/slurm/merge.sbatch N OUT
# (afterok would leave it pending for ever once a task has failed). If runs are missing, the log
# names them and how many per shard, and the job exits non-zero (state FAILED): submit the failed
# tasks again (scripts/slurm/submit.sh --array K ...) and merge again.
#SBATCH --job-name=swarm-merge
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --open-mode=append
#SBATCH --output=logs/merge.log
set -uo pipefail

die() { echo "merge.sbatch: $*" >&2; exit 2; }
[ $# -ge 2 ] || die "usage: sbatch --dependency=afterany:JOB merge.sbatch N OUT [swarm figures options ...]"
n=$1 out=$2
shift 2
[[ $n =~ ^[1-9][0-9]*$ ]] || die "N '$n': the number of shards, a positive integer"
dirs=()
for k in $(seq 1 "$n"); do
  dirs+=(--dir "$out/shard-$k")
done
echo "merge of $n shards of $out: job ${SLURM_JOB_ID:-?} on $(hostname), $(date -u +%FT%TZ)"
"${SWARM:-swarm}" figures "${dirs[@]}" --out "$out/merged" "$@"
status=$?
echo "merge: exit status $status, $(date -u +%FT%TZ)"
exit "$status"
