#!/bin/bash
# One shard of a `swarm experiment` sweep per Slurm array task (docs/sweeps.md).
#
#   scripts/slurm/submit.sh CONFIG N OUT [swarm experiment options ...]    # array + merge job
# or by hand:
#   mkdir -p logs
#   sbatch --array=1-N scripts/slurm/sweep.sbatch CONFIG N OUT [swarm experiment options ...]
#
# Task K (the array task id, 1..N) runs `swarm experiment --shard K/N --resume --out OUT/shard-K`.
# N is the number of shards, given as an argument: SLURM_ARRAY_TASK_COUNT is the size of the
# array as submitted, 1 for a single task submitted again (`--array=7`). A requeued or submitted
# again task continues where it stopped (--resume). Slurm requeues a task (--requeue) when its node
# fails or it is preempted, not when it reaches its time limit: USR1, sent 300 s before the limit
# (--signal), makes the task requeue itself, at most SWEEP_MAX_REQUEUES (5) times. `swarm` is
# $SWARM if set, else the one on PATH; it runs with --threads SLURM_CPUS_PER_TASK.
#SBATCH --job-name=swarm-sweep
#SBATCH --cpus-per-task=8
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --signal=B:USR1@300
#SBATCH --open-mode=append
#SBATCH --output=logs/shard-%a.log
set -uo pipefail

die() { echo "sweep.sbatch: $*" >&2; exit 2; }
[ $# -ge 3 ] || die "usage: sbatch --array=1-N sweep.sbatch CONFIG N OUT [swarm experiment options ...]"
config=$1 n=$2 out=$3
shift 3
[[ $n =~ ^[1-9][0-9]*$ ]] || die "N '$n': the number of shards, a positive integer"
k=${SLURM_ARRAY_TASK_ID:-}
[ -n "$k" ] || die "not an array task: submit with --array=1-$n"
[[ $k =~ ^[0-9]+$ ]] && [ "$k" -ge 1 ] && [ "$k" -le "$n" ] ||
  die "array task $k: the task ids are the shard numbers 1..$n (--array=1-$n, not 0-$((n - 1)))"
swarm=${SWARM:-swarm}
restarts=${SLURM_RESTART_COUNT:-0}
task="${SLURM_ARRAY_JOB_ID}_${k}"

requeue_before_time_limit() {
  if [ "$restarts" -lt "${SWEEP_MAX_REQUEUES:-5}" ]; then
    echo "shard $k/$n: the time limit is near; requeueing $task to resume (restart $((restarts + 1)))" >&2
    scontrol requeue "$task" || echo "shard $k/$n: scontrol requeue $task failed" >&2
  else
    echo "shard $k/$n: the time limit is near and $task was requeued $restarts times already; stopping" >&2
  fi
}
trap requeue_before_time_limit USR1

echo "shard $k/$n: job $task (restart $restarts) on $(hostname), $(date -u +%FT%TZ)"
srun --ntasks=1 "$swarm" experiment --config "$config" --no-figures --resume \
  --threads "${SLURM_CPUS_PER_TASK:-1}" --shard "$k/$n" --out "$out/shard-$k" "$@" &
pid=$!
# `wait` returns early when the trap runs; wait again until the step has ended.
while :; do
  wait "$pid"
  status=$?
  kill -0 "$pid" 2>/dev/null || break
done
echo "shard $k/$n: exit status $status, $(date -u +%FT%TZ)"
exit "$status"
