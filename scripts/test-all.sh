#!/usr/bin/env bash
# The README's test command: formatting, lints, and every test of the workspace
# (unit, property, integration over DDS, CLI and launcher tests).
set -euo pipefail
cd "$(dirname "$0")/.."
echo "== vendor/rustdds, vendor/ros2-client = their crates.io releases + vendor/<crate>-patches (fetched through cargo)"
bash scripts/check-vendor.sh
echo "== cargo fmt --check"
cargo fmt --all --check
echo "== cargo clippy (-D warnings)"
cargo clippy --workspace --all-targets -- -D warnings
echo "== cargo test"
# Every test target; benches are left to `cargo bench` (they print figures, they are not tests).
cargo test --workspace --lib --bins --tests --examples
echo "== doc tests"
cargo test --workspace --doc
echo "== Slurm (a one-node cluster of its own, as root: the job array of scripts/slurm/ and its merge; about 2 minutes)"
# The swarm binary `cargo test` just built (debug).
SWARM="${CARGO_TARGET_DIR:-target}/debug/swarm" bash tests/slurm/run.sh
echo "== interop (rclpy on Fast DDS, the Jazzy wheels; installs .venv from PyPI on first use)"
# The node binaries `cargo test` just built (debug); saves a release build of the workspace.
INTEROP_PROFILE=debug bash tests/interop/run.sh
echo "== REP-2011 type hashes: msgs/tests/golden/type_hashes.txt recomputed by rosidl from the wheels and the .msg/.srv copies"
.venv/bin/python tests/interop/type_hashes.py --check
echo "== Crazyswarm2 in the loop (crazyflie_sim with the firmware's controllers, built under ~/.cache on first use; about 5 minutes)"
CF_SIM_ENV=$(bash scripts/setup-crazyswarm2-sim.sh)
export CF_SIM_ENV
python3 tests/crazyswarm2/check_hashes.py "$(dirname "$CF_SIM_ENV")/install"
# A start-up where a controller never answers step 0 is a known DDS join failure (one flight in
# 13 here): the flights run once more before the step fails, as the interop runner retries a
# start-up hang.
cargo test --test crazyswarm2 -- --ignored --test-threads 1 ||
  { echo "crazyswarm2: a flight failed; running the flights once more"; cargo test --test crazyswarm2 -- --ignored --test-threads 1; }
echo "== DDS Security (coverage-nodes with --features security: RustDDS security, OpenSSL; after the interop step, which made .venv)"
cargo clippy -p coverage-nodes --features security --all-targets -- -D warnings
cargo test -p coverage-nodes --features security --lib --test security
