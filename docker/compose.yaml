# The real-time demo: every node of coverage-swarm in one container, on DDS domain 0.
# From the repository root:  docker compose -f docker/compose.yaml up --build
# ROS 2 tools on the host see the topics with network_mode: host (RustDDS speaks UDPv4 only).
services:
  demo:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: coverage-swarm
    network_mode: host
    environment:
      ROS_DOMAIN_ID: "0"
      RUST_LOG: info
    command: ["swarm", "launch", "launch_specs/demo.yaml"]
