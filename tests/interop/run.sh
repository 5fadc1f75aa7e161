#!/usr/bin/env bash
# Interop tests: the Rust nodes (release binaries, separate processes) against real rclpy on Fast DDS.
#   bash tests/interop/run.sh [test_name ...]     (default: every tests/interop/test_*.py)
# Creates/reuses .venv (scripts/setup-venv.sh), builds the interface package coverage_swarm_msgs into
# MSGS_PREFIX (default out/msgs; scripts/build-msgs.sh, a no-op when up to date) and sources its
# setup.sh, builds the release binaries and the msgs_probe example (a no-op when up to date;
# INTEROP_NO_BUILD=1 or BIN_DIR=<dir> skips it; INTEROP_PROFILE=debug uses target/debug), then runs
# each test on its own ROS_DOMAIN_ID (INTEROP_DOMAIN_BASE, default 70 or 86 by PID, + the test's index)
# with a 120 s timeout (a test file may set another with a line `# interop-timeout-s: N`).
# Node logs: out/interop/<test>-d<domain>/.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$ROOT"
t0=$(date +%s)
bash scripts/setup-venv.sh
MSGS_PREFIX="${MSGS_PREFIX:-$ROOT/out/msgs}"
bash scripts/build-msgs.sh "$MSGS_PREFIX"
. "$MSGS_PREFIX/setup.sh"
profile="${INTEROP_PROFILE:-release}"   # or debug: the binaries `cargo test` already built
if [[ "${INTEROP_NO_BUILD:-0}" != 1 && -z "${BIN_DIR:-}" ]]; then
  if [[ "$profile" == release ]]; then cargo build --release --workspace --bins --example msgs_probe --quiet
  else cargo build --workspace --bins --example msgs_probe --quiet; fi
fi
export BIN_DIR="${BIN_DIR:-${CARGO_TARGET_DIR:-$ROOT/target}/$profile}"
# Domains 70..101: below 102, so DDS ports stay out of Linux's ephemeral range (32768+); the cargo tests use 60..65.
# A run of n tests uses base + 0..n-1 for the tests and base + n.. for its retries, 16 domains in all.
base="${INTEROP_DOMAIN_BASE:-$((70 + 16 * ($$ % 2)))}"
if [[ $# -gt 0 ]]; then tests=("$@"); else tests=(tests/interop/test_*.py); fi
if [[ ${#tests[@]} -gt 12 ]]; then echo "run.sh: more than 12 tests: widen the domain ranges" >&2; exit 2; fi
fails=0; retries=0; i=0
for t in "${tests[@]}"; do
  [[ -f "$t" ]] || t="tests/interop/${t%.py}.py"
  d=$((base + i)); i=$((i + 1))
  limit=$(sed -n 's/^# interop-timeout-s: *\([0-9]\+\).*/\1/p' "$t" | head -1); limit="${limit:-120}"
  rc=0; ROS_DOMAIN_ID=$d timeout -s TERM -k 10 "$limit" "$ROOT/.venv/bin/python" "$t" || rc=$?
  if [[ $rc -eq 3 && $((${#tests[@]} + retries)) -lt 16 ]]; then
    # Exit 3 = a Rust node hung in its start-up (never logged its first line). Cause found and fixed in
    # vendor/rustdds (a discovery deadlock, PATCHED.md); the retry stays as a guard and is reported.
    d=$((base + ${#tests[@]} + retries)); retries=$((retries + 1))
    echo "RETRY $t on ROS_DOMAIN_ID=$d (a node hung at start-up)"
    rc=0; ROS_DOMAIN_ID=$d timeout -s TERM -k 10 "$limit" "$ROOT/.venv/bin/python" "$t" || rc=$?
  fi
  [[ $rc -eq 0 ]] || fails=$((fails + 1))
done
echo "interop: $((i - fails))/$i passed ($retries retried after a start-up hang) in $(( $(date +%s) - t0 )) s"
[[ $fails -eq 0 ]]
