#!/usr/bin/env bash
# Benchmark of the multi-host harness (scripts/hosts.sh; prints figures, asserts nothing):
#  - real time at 50 Hz, controllers on --sync latest and on --sync step: pose → cmd_vel latency
#    p50/p99 (steps after the start-up step 0) and missed ticks, every robot's controller on its own
#    host, at each loss rate, beside the reference: the same run with every node on the ground host
#    (no lossy link);
#  - lockstep: the real-time factor at each loss rate.
# Conditions are interleaved within each repeat, so machine load affects them alike.
#   bash scripts/hosts-bench.sh [--repeats N] [--loss "0 5 20"] [--realtime-s S] [--lockstep-s S] [--bin DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=3 losses="0 5 20" rt_s=10 ls_s=20 bin=target/release
while [ $# -gt 0 ]; do
  case "$1" in
    --repeats) repeats=$2 ;; --loss) losses=$2 ;; --realtime-s) rt_s=$2 ;; --lockstep-s) ls_s=$2 ;; --bin) bin=$2 ;;
    *) echo "hosts-bench.sh: unknown option '$1'" >&2; exit 2 ;;
  esac
  shift 2
done
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
h() { bash scripts/hosts.sh --bin "$bin" --out "$out/run" "$@" >/dev/null 2>&1 || echo "hosts.sh $* failed" >&2; }
lat() { grep -o 'p50 [0-9.]* ms, p99 [0-9.]* ms, max [0-9.]* ms; [0-9]* missed ticks' "$out/run/swarm_sim.log" || echo "no figures"; }
rtf() { grep -o '([0-9.]*× real time)' "$out/run/swarm_sim.log" | tail -1 || echo "(failed)"; }
for rep in $(seq 1 "$repeats"); do
  for sync in latest step; do
    h --mode realtime --duration-s "$rt_s" --remote "" --sync "$sync"
    echo "repeat $rep  real time --sync $sync, reference (every node on one host): $(lat)"
    for loss in $losses; do
      h --mode realtime --duration-s "$rt_s" --loss "$loss" --sync "$sync"
      echo "repeat $rep  real time --sync $sync, controllers on 6 robot hosts, loss $loss %: $(lat)"
    done
  done
  for loss in $losses; do
    h --mode lockstep --duration-s "$ls_s" --loss "$loss"
    echo "repeat $rep  lockstep ${ls_s} s, controllers on 6 robot hosts, loss $loss %: $(rtf)"
  done
done
