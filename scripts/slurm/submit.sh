#!/usr/bin/env bash
# Submits a sweep to Slurm (docs/sweeps.md): the shards as a job array of sweep.sbatch, then
# merge.sbatch to run once every task has ended (afterany). Logs go to OUT/logs/ (created here:
# Slurm fails a task whose --output directory does not exist), appended to on a requeue or a
# resubmission.
#
#   scripts/slurm/submit.sh [--array LIST] [--sbatch OPTION]... CONFIG N OUT [swarm experiment options ...]
#
# --array LIST  the shards to submit (default 1-N), e.g. `--array 7` to submit shard 7 again; a
#               new merge job follows them.
# --sbatch OPT  an option for both sbatch calls (repeatable), e.g. --sbatch --partition=long.
#               --sbatch-array OPT is for the array job only, e.g. --sbatch-array --cpus-per-task=4.
# Prints the two job ids: `array JOB` and `merge JOB`.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
array=
common=()
array_only=()
while [ $# -gt 0 ]; do
  case $1 in
    --array) array=${2:?--array needs a list}; shift 2 ;;
    --sbatch) common+=("${2:?--sbatch needs an option}"); shift 2 ;;
    --sbatch-array) array_only+=("${2:?--sbatch-array needs an option}"); shift 2 ;;
    --) shift; break ;;
    -*) echo "submit.sh: unknown option $1" >&2; exit 2 ;;
    *) break ;;
  esac
done
[ $# -ge 3 ] || { echo "usage: submit.sh [--array LIST] [--sbatch OPT]... CONFIG N OUT [swarm experiment options ...]" >&2; exit 2; }
config=$1 n=$2 out=$3
shift 3
[[ $n =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: N '$n': the number of shards, a positive integer" >&2; exit 2; }
[ -f "$config" ] || { echo "submit.sh: CONFIG $config: no such file" >&2; exit 2; }
mkdir -p "$out/logs"
jid=$(sbatch --parsable "${common[@]}" "${array_only[@]}" --array="${array:-1-$n}" \
  --output="$out/logs/shard-%a.log" "$here/sweep.sbatch" "$config" "$n" "$out" "$@")
jid=${jid%%;*}
mid=$(sbatch --parsable "${common[@]}" --dependency="afterany:$jid" --output="$out/logs/merge.log" \
  "$here/merge.sbatch" "$n" "$out")
mid=${mid%%;*}
echo "array $jid"
echo "merge $mid"
