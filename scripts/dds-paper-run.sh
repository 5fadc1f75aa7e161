#!/usr/bin/env bash
# The main job over DDS: the paper's clustered heterogeneous scenario, ℓ = 3, 120 s, every node a
# separate process in lockstep at full speed (progress: sim time and ζ on stderr), then the same
# run record and figures as the headless runner in out/dds/.
#   bash scripts/dds-paper-run.sh [name:=value ...]     e.g. start:=4
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace --bins
rm -f out/dds/runs/clustered-heterogeneous.jsonl
./target/release/swarm launch launch_specs/paper_clustered_heterogeneous.yaml "$@"
./target/release/swarm figures --config config/paper.yaml --dir out/dds
echo "run record: out/dds/runs/clustered-heterogeneous.jsonl; summary and figures: out/dds/"
