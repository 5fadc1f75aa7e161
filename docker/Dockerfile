# Multi-stage build: the workspace's release binaries on a ROS 2 Jazzy runtime image.
# Build from the repository root:  docker build -f docker/Dockerfile -t coverage-swarm .
FROM rust:1-bookworm AS builder
WORKDIR /src
COPY Cargo.toml Cargo.lock rustfmt.toml ./
COPY core ./core
COPY msgs ./msgs
COPY nodes ./nodes
COPY src ./src
COPY vendor ./vendor
# Declared in the root manifest ([[bench]] scale): cargo refuses a manifest whose targets are missing.
COPY benches ./benches
COPY .cargo ./.cargo
COPY config ./config
RUN cargo build --release --locked --workspace --bins

FROM ros:jazzy
# Binaries next to each other: `swarm launch` looks node executables up beside itself.
COPY --from=builder /src/target/release/swarm \
     /src/target/release/swarm_sim \
     /src/target/release/task_allocator \
     /src/target/release/density_server \
     /src/target/release/coverage_controller \
     /src/target/release/swarm_viz \
     /opt/coverage_swarm/bin/
COPY config /opt/coverage_swarm/config
COPY launch_specs /opt/coverage_swarm/launch_specs
ENV PATH=/opt/coverage_swarm/bin:$PATH \
    RUST_LOG=info
WORKDIR /opt/coverage_swarm
# The launch specs find the config as $(dirname)/../config/paper.yaml.
CMD ["swarm", "launch", "launch_specs/demo.yaml"]
