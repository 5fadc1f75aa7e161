#!/usr/bin/env bash
# Sweeps on a real scheduler (docs/sweeps.md, scripts/slurm/): starts a one-node Slurm cluster of its
# own (munged, slurmctld and slurmd of Debian's munge and slurm-wlm, as root, a throwaway key and
# config in a temporary directory, all stopped on exit), submits a small sweep of config/paper.yaml
# with scripts/slurm/submit.sh and checks that the merge equals an unsharded `swarm experiment` of
# the same sweep: summaries byte for byte, records without their wall_time_s. On the way it checks
# what a real Slurm run showed (issue 26, item 5):
#   - submit.sh creates OUT/logs/ (Slurm fails a task whose --output directory is missing: 0:53);
#   - a shard that fails for good still gets a merge (afterany), which fails naming the missing
#     runs, while an afterok job stays pending with DependencyNeverSatisfied; submitting that
#     shard again (--array K: SLURM_ARRAY_TASK_COUNT is 1, N stays 3) and merging again gives the
#     complete result;
#   - a task requeues itself on USR1 before its time limit (--signal=B:USR1@...), restarts with
#     --resume and appends to its log (--open-mode=append); a job at its time limit (TIMEOUT) is
#     not requeued even with --requeue;
#   - the task ids are the shard numbers 1..N: task 0 (an --array=0-... submission) fails naming them.
# Takes about 95 s, most of it waiting for Slurm's time-limit checks (every 30 s).
#
#   sudo tests/slurm/run.sh          # SWARM=... (default target/debug/swarm of this checkout)
#   KEEP=1 tests/slurm/run.sh        # keep the temporary directory (kept anyway on failure)
set -euo pipefail
cd "$(dirname "$0")/../.."
repo=$(pwd)
export PATH=$PATH:/usr/sbin:/sbin
# Nothing of an enclosing Slurm job or another cluster's SLURM_CONF: this test's commands talk to its own.
unset "${!SLURM_@}"
swarm=${SWARM:-$repo/target/debug/swarm}
case $swarm in /*) ;; *) swarm=$repo/$swarm ;; esac
config=config/paper.yaml
n=3
sweep=(--scenarios uniform-homogeneous,clustered-heterogeneous --regions 1..2 --starts 3 --duration-s 5)
runs_per_shard=4 # 2 scenarios × 2 ℓ × 3 starts = 12 runs, 4 per shard

say() { echo "tests/slurm: $*"; }
failure=
fail() {
  failure=$*
  echo "tests/slurm: FAIL: $*" >&2
  exit 1
}

missing=()
for c in munged munge slurmctld slurmd sbatch scontrol squeue scancel sinfo python3; do
  command -v "$c" >/dev/null 2>&1 || missing+=("$c")
done
[ ${#missing[@]} -eq 0 ] ||
  fail "not installed: ${missing[*]} (Debian: apt-get install -y slurm-wlm munge; .ci/run installs them)"
[ "$(id -u)" -eq 0 ] || fail "must run as root: it starts munged, slurmctld and slurmd (SlurmUser=root)"
[ -x "$swarm" ] || fail "no swarm binary at $swarm (cargo build, or set SWARM)"

tmp=$(mktemp -d /tmp/swarm-slurm.XXXXXX)
pids=()
finished=0
stop_cluster() {
  local status=$? p i
  set +e
  if [ -n "${SLURM_CONF:-}" ] && [ ${#pids[@]} -ge 2 ]; then
    # Cancel what is left, then let the jobs' processes end before slurmd goes.
    squeue -h -o %A 2>/dev/null | sort -u | xargs -r scancel 2>/dev/null
    for i in $(seq 1 40); do
      [ -z "$(squeue -h -o %A 2>/dev/null)" ] && break
      sleep 0.5
    done
  fi
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    kill "${pids[i]}" 2>/dev/null
  done
  for p in "${pids[@]}"; do
    for i in $(seq 1 20); do
      kill -0 "$p" 2>/dev/null || break
      sleep 0.25
    done
    kill -9 "$p" 2>/dev/null
  done
  if [ "$finished" = 1 ] && [ -z "${KEEP:-}" ]; then
    rm -rf "$tmp"
  else
    if [ "$finished" != 1 ]; then
      for f in "$tmp"/log/*.log "$tmp"/out/logs/* "$tmp"/logs/*; do
        [ -f "$f" ] || continue
        echo "--- $f (last lines)" >&2
        tail -n 15 "$f" >&2
      done
    fi
    echo "tests/slurm: kept $tmp" >&2
    [ -z "$failure" ] || echo "tests/slurm: FAIL: $failure" >&2
  fi
  exit "$status"
}
trap stop_cluster EXIT
trap 'exit 130' INT TERM

# wait_until SECONDS WHAT COMMAND...: polls COMMAND every 0.5 s until it succeeds, failing after SECONDS.
wait_until() {
  local limit=$1 what=$2
  shift 2
  local deadline=$((SECONDS + limit))
  until "$@"; do
    [ "$SECONDS" -lt "$deadline" ] || fail "timed out after $limit s waiting for $what"
    sleep 0.5
  done
}

## A one-node cluster
mkdir -p "$tmp"/{munge,state,spool,log,logs}
chmod 700 "$tmp"/munge
chmod 755 "$tmp"
head -c 1024 /dev/urandom >"$tmp/munge/munge.key"
chmod 400 "$tmp/munge/munge.key"
sock=$tmp/munge.socket
read -r ctld_port slurmd_port < <(python3 -c '
import socket
s = [socket.socket() for _ in range(2)]
for x in s: x.bind(("", 0))
print(*(x.getsockname()[1] for x in s))')
host=$(hostname -s)
cpus=$(nproc)
export SLURM_CONF=$tmp/slurm.conf
cat >"$SLURM_CONF" <<EOF
ClusterName=swarmtest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# cred_expire is also how long a requeued job waits before it may start again (default 120 s).
AuthInfo=socket=$sock,cred_expire=5
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# One line per ended job (and per requeue), read by the test: no slurmdbd here, so no sacct.
JobCompType=jobcomp/filetxt
JobCompLoc=$tmp/jobcomp.txt
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/builtin
SchedulerParameters=sched_interval=1
MailProg=/bin/true
MpiDefault=none
ReturnToService=2
MinJobAge=30
SlurmdParameters=config_overrides
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF

munged -F -f --key-file="$tmp/munge/munge.key" --socket="$sock" --pid-file="$tmp/munge/munged.pid" \
  --seed-file="$tmp/munge/munged.seed" >"$tmp/log/munged.log" 2>&1 &
pids+=($!)
munge_ok() { munge -n -S "$sock" 2>/dev/null | unmunge -S "$sock" >/dev/null 2>&1; }
wait_until 10 "munged to answer on $sock" munge_ok
slurmctld -D -i >"$tmp/log/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -N "$host" >"$tmp/log/slurmd.out" 2>&1 &
pids+=($!)
node_idle() { [ "$(sinfo -h -N -n "$host" -o %T 2>/dev/null)" = idle ]; }
wait_until 30 "node $host to be idle (slurmctld port $ctld_port, slurmd port $slurmd_port)" node_idle
say "cluster up: node $host, $cpus CPU(s), slurmctld port $ctld_port, in $tmp"

## Job states from the completion log
# comp_state JOB [TASK]: JobState of the last completion record of job JOB (array task TASK of
# array job JOB), empty if it has none yet. A requeue writes a record with JobState=PENDING.
comp_state() {
  [ -f "$tmp/jobcomp.txt" ] || return 0
  if [ $# -eq 2 ]; then
    grep -E " ArrayJobId=$1 ArrayTaskId=$2 " "$tmp/jobcomp.txt" || true
  else
    grep -E "^JobId=$1 " "$tmp/jobcomp.txt" | grep -v ' ArrayJobId=' || true
  fi | tail -n 1 | grep -o -E 'JobState=[A-Z_]+' | cut -d= -f2
}
comp_field() { # comp_field FIELD JOB [TASK]: FIELD of that record
  local f=$1
  shift
  if [ $# -eq 2 ]; then
    grep -E " ArrayJobId=$1 ArrayTaskId=$2 " "$tmp/jobcomp.txt"
  else
    grep -E "^JobId=$1 " "$tmp/jobcomp.txt" | grep -v ' ArrayJobId='
  fi | tail -n 1 | grep -o -E " $f=[^ ]*" | cut -d= -f2
}
ended() { case $(comp_state "$@") in "" | PENDING | REQUEUE*) return 1 ;; *) return 0 ;; esac }
expect_state() { # expect_state STATE JOB [TASK]
  local want=$1
  shift
  local got
  got=$(comp_state "$@")
  [ "$got" = "$want" ] || fail "job $* ended $got, expected $want"
}
contains() { # contains FILE TEXT: FILE holds the fixed string TEXT
  grep -q -F -- "$2" "$1" || fail "$1 does not contain '$2'"
}

## Slurm's own behaviour that the scripts work around (docs/sweeps.md)
nodir=$(sbatch --parsable --cpus-per-task=1 --output="$tmp/no-such-dir/x.log" --wrap true)
timeout_job=$(sbatch --parsable --cpus-per-task=1 --requeue --time=1 --output="$tmp/logs/timeout.log" --wrap 'sleep 600')
zero=$(sbatch --parsable --array=0 --cpus-per-task=1 --output="$tmp/logs/zero-%a.log" \
  scripts/slurm/sweep.sbatch "$config" "$n" "$tmp/out-zero" "${sweep[@]}")

## The unsharded reference
"$swarm" experiment --config "$config" "${sweep[@]}" --threads 1 --no-figures --out "$tmp/whole" 2>"$tmp/log/whole.log" ||
  fail "the unsharded swarm experiment failed: $(tail -n 5 "$tmp/log/whole.log")"

## The sweep, first submission: shard 2 fails for good, shard 1 requeues itself before its time limit
out=$tmp/out
wrapper=$tmp/swarm-wrapper
cat >"$wrapper" <<EOF
#!/bin/bash
# swarm for the first submission: shard 2 fails; shard 1's first attempt records its runs, then
# waits for the time-limit signal (USR1) that makes its batch script requeue it.
case " \$* " in
  *" --shard 2/$n "*) echo "swarm-wrapper: shard 2/$n fails on purpose" >&2; exit 3 ;;
  *" --shard 1/$n "*)
    if [ "\${SLURM_RESTART_COUNT:-0}" = 0 ]; then
      "$swarm" "\$@" || exit
      echo "swarm-wrapper: shard 1/$n recorded its runs; waiting for the time limit" >&2
      exec sleep 600
    fi ;;
esac
exec "$swarm" "\$@"
EOF
chmod +x "$wrapper"
# --time=2 with USR1 at 110 s before it: Slurm sends the signal at its first time-limit check
# (every 30 s), long before the limit. Tasks of 1 CPU: the node has $cpus.
sub1=$(SWARM=$wrapper scripts/slurm/submit.sh --sbatch-array --cpus-per-task=1 --sbatch-array --time=2 \
  --sbatch-array --signal=B:USR1@110 "$config" "$n" "$out" "${sweep[@]}")
array1=$(sed -n 's/^array //p' <<<"$sub1")
merge1=$(sed -n 's/^merge //p' <<<"$sub1")
[ -n "$array1" ] && [ -n "$merge1" ] || fail "submit.sh printed '$sub1', not 'array JOB' and 'merge JOB'"
[ -d "$out/logs" ] || fail "submit.sh did not create $out/logs"
afterok=$(sbatch --parsable --cpus-per-task=1 --dependency="afterok:$array1" --output="$tmp/logs/afterok.log" --wrap true)
say "submitted array $array1 (tasks 1-$n), merge $merge1 (afterany), an afterok job $afterok"

wait_until 240 "the first merge job $merge1" ended "$merge1"
for k in $(seq 1 "$n"); do
  wait_until 10 "task ${array1}_$k" ended "$array1" "$k"
done
expect_state COMPLETED "$array1" 1
expect_state FAILED "$array1" 2
[ "$(comp_field ExitCode "$array1" 2)" = 3:0 ] || fail "task ${array1}_2 exit code $(comp_field ExitCode "$array1" 2), expected 3:0"
expect_state COMPLETED "$array1" 3
grep -E " ArrayJobId=$array1 ArrayTaskId=1 " "$tmp/jobcomp.txt" | grep -q 'JobState=PENDING' ||
  fail "task ${array1}_1 was not requeued (no requeue record in the completion log)"
log1=$out/logs/shard-1.log
contains "$log1" "shard 1/$n: job ${array1}_1 (restart 0)"
contains "$log1" "swarm-wrapper: shard 1/$n recorded its runs"
contains "$log1" "shard 1/$n: the time limit is near; requeueing ${array1}_1 to resume (restart 1)"
contains "$log1" "shard 1/$n: job ${array1}_1 (restart 1)"
contains "$log1" "shard 1/$n: $runs_per_shard of 12 runs"
contains "$log1" "$runs_per_shard already recorded, 0 to run"
contains "$log1" "shard 1/$n: exit status 0"
contains "$out/logs/shard-2.log" "swarm-wrapper: shard 2/$n fails on purpose"
contains "$out/logs/shard-2.log" "shard 2/$n: exit status 3"
contains "$out/logs/shard-3.log" "shard 3/$n: exit status 0"
expect_state FAILED "$merge1"
contains "$out/logs/merge.log" "missing per shard: shard 2/$n: $runs_per_shard"
[ ! -e "$out/merged/summary.json" ] || fail "the failed merge wrote $out/merged/summary.json"
dep_never() { scontrol show job -o "$afterok" 2>/dev/null | grep -q 'Reason=DependencyNeverSatisfied'; }
wait_until 20 "the afterok job $afterok to be pending with DependencyNeverSatisfied" dep_never
scontrol show job -o "$afterok" | grep -q 'JobState=PENDING' || fail "the afterok job $afterok is not pending"
scancel "$afterok"
say "first submission: shard 2 failed, shard 1 requeued itself and resumed, the merge ran and named the missing runs; afterok never runs"

## Shard 2 submitted again, with the real swarm, and merged again
sub2=$(SWARM=$swarm scripts/slurm/submit.sh --array 2 --sbatch-array --cpus-per-task=1 "$config" "$n" "$out" "${sweep[@]}")
array2=$(sed -n 's/^array //p' <<<"$sub2")
merge2=$(sed -n 's/^merge //p' <<<"$sub2")
wait_until 90 "the second merge job $merge2" ended "$merge2"
expect_state COMPLETED "$array2" 2
expect_state COMPLETED "$merge2"
log2=$out/logs/shard-2.log
contains "$log2" "swarm-wrapper: shard 2/$n fails on purpose" # the first attempt, kept (appended)
contains "$log2" "shard 2/$n: job ${array2}_2 (restart 0)"
contains "$log2" "shard 2/$n: $runs_per_shard of 12 runs"
contains "$log2" "shard 2/$n: exit status 0"
[ "$(grep -c '^merge of ' "$out/logs/merge.log")" = 2 ] || fail "$out/logs/merge.log does not hold both merges"
contains "$out/logs/merge.log" "merge: exit status 0"
for k in 0 4; do
  [ ! -e "$out/shard-$k" ] || fail "$out/shard-$k exists: shards are numbered 1..$n"
done
say "shard 2 submitted again (--array 2) and merged: complete"

## The merge equals the unsharded run
for f in summary.json summary.md confidence.json confidence.md safety.json safety.md manifest.json; do
  [ -f "$tmp/whole/$f" ] || continue
  cmp -s "$tmp/whole/$f" "$out/merged/$f" || fail "$out/merged/$f differs from the unsharded $tmp/whole/$f"
done
(cd "$tmp/whole/runs" && ls) >"$tmp/runs.whole"
(cd "$out/merged/runs" && ls) >"$tmp/runs.merged"
cmp -s "$tmp/runs.whole" "$tmp/runs.merged" || fail "the merged runs/ holds $(tr '\n' ' ' <"$tmp/runs.merged"), the unsharded $(tr '\n' ' ' <"$tmp/runs.whole")"
# The records without their wall time (the last field), byte for byte otherwise (as tests/sweep.rs).
strip() { sed 's/,"wall_time_s":[^,]*}$//' "$1"; }
records=0
for f in $(cat "$tmp/runs.whole"); do
  for d in "$tmp/whole" "$out/merged"; do
    ! grep -q -v ',"wall_time_s":[^,]*}$' "$d/runs/$f" || fail "$d/runs/$f: a record without a trailing wall_time_s"
  done
  cmp -s <(strip "$tmp/whole/runs/$f") <(strip "$out/merged/runs/$f") || fail "the merged records runs/$f differ from the unsharded ones (wall time aside)"
  records=$((records + $(wc -l <"$tmp/whole/runs/$f")))
done
[ "$records" = 12 ] || fail "the unsharded run has $records records, expected 12"
say "merged summary, confidence intervals, manifest and $records records equal the unsharded run"

## Slurm's behaviour, checked on this version (the reasons for what the scripts do)
wait_until 10 "the job $nodir writing to a missing directory" ended "$nodir"
expect_state FAILED "$nodir"
[ "$(comp_field ExitCode "$nodir")" = 0:53 ] || fail "job $nodir exit code $(comp_field ExitCode "$nodir"), expected 0:53"
wait_until 10 "task ${zero}_0" ended "$zero" 0
expect_state FAILED "$zero" 0
contains "$tmp/logs/zero-0.log" "array task 0: the task ids are the shard numbers 1..$n (--array=1-$n, not 0-$((n - 1)))"
[ ! -e "$tmp/out-zero" ] || fail "task ${zero}_0 created $tmp/out-zero"
wait_until 120 "the job $timeout_job to reach its time limit" ended "$timeout_job"
expect_state TIMEOUT "$timeout_job"
sleep 2
scontrol show job -o "$timeout_job" | grep -q 'JobState=TIMEOUT .*Restarts=0 ' ||
  fail "the TIMEOUT job $timeout_job was requeued: $(scontrol show job -o "$timeout_job" | grep -o -E 'JobState=[^ ]+|Restarts=[^ ]+' | tr '\n' ' ')"
say "Slurm: a missing --output directory fails the job (0:53); a time limit ends a --requeue job as TIMEOUT, not requeued"

finished=1
say "ok ($SECONDS s)"
