#!/usr/bin/env bash
# Interop tests: the Rust nodes (release binaries, separate processes) against real rclpy on Fast DDS.
#   bash tests/interop/run.sh [test_name ...]     (default: every tests/interop/test_*.py)
# Creates/reuses .venv (scripts/setup-venv.sh), builds the release binaries (a no-op when up to date;
# INTEROP_NO_BUILD=1 skips it), then runs each test on its own ROS_DOMAIN_ID (INTEROP_DOMAIN_BASE,
# default 120 + 5·(PID mod 20), + the test's index) with a 120 s timeout. Node logs: out/interop/<test>/.
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$ROOT"
t0=$(date +%s)
bash scripts/setup-venv.sh
if [[ "${INTEROP_NO_BUILD:-0}" != 1 ]]; then
  cargo build --release --workspace --bins --quiet
fi
export BIN_DIR="${BIN_DIR:-${CARGO_TARGET_DIR:-$ROOT/target}/release}"
base="${INTEROP_DOMAIN_BASE:-$((120 + 5 * ($$ % 20)))}"
if [[ $# -gt 0 ]]; then tests=("$@"); else tests=(tests/interop/test_*.py); fi
fails=0; i=0
for t in "${tests[@]}"; do
  [[ -f "$t" ]] || t="tests/interop/${t%.py}.py"
  d=$((base + i)); i=$((i + 1))
  if ! ROS_DOMAIN_ID=$d timeout -s TERM -k 10 120 "$ROOT/.venv/bin/python" "$t"; then
    fails=$((fails + 1))
  fi
done
echo "interop: $((i - fails))/$i passed in $(( $(date +%s) - t0 )) s"
[[ $fails -eq 0 ]]
