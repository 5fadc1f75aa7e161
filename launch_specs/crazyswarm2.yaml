# The mission on Crazyflies: the project's nodes against a running Crazyswarm2 server (the
# hardware's crazyflie_server, or crazyflie_sim); this spec does not start Crazyswarm2.
#   swarm launch launch_specs/crazyswarm2.yaml config:=config/arena.yaml crazyflies:=config/crazyflies-arena.yaml duration:=20
# One task_allocator, one density_server per region 1..ℓ, one coverage_controller per robot,
# swarm_viz (viz:=true), and crazyflie_bridge last, which takes off, covers for `duration` seconds and lands (docs/hardware.md).
# crazyflie_sim: the defaults (every node on Crazyswarm2's /clock, poses from /tf); hardware:
# sim:=false pose_source:=pose (wall time, poses from each /cfK/pose).
# Supervision: crazyflie_bridge and task_allocator are on_exit: shutdown (the launch ends when the
# bridge has landed every robot, and fails unless that exit is 0); a controller or density server
# that dies is started again respawn_delay later. One dead-man limit: stale_after_ms is both the
# controllers' staleness limit and the bridge's command timeout (a robot without fresh commands
# hovers, then lands after the config's flight.hover_before_land_s).
launch:
  - arg: { name: "config", default: "$(dirname)/../config/arena.yaml", description: "the arena config (with a flight section)" }
  - arg: { name: "crazyflies", default: "$(dirname)/../config/crazyflies-arena.yaml", description: "Crazyswarm2's crazyflies.yaml: robot N is its N-th enabled entry" }
  - arg: { name: "scenario", default: "arena", description: "a scenario of the config" }
  - arg: { name: "regions", default: "$(allocation_regions $(var config))", description: "ℓ (default: the config's allocation.regions)" }
  - arg: { name: "start", default: "0", description: "base-station set, 0-based" }
  - arg: { name: "duration", default: "20", description: "coverage time after the take-off, seconds" }
  - arg: { name: "sim", default: "true", description: "true: every node on Crazyswarm2's /clock (crazyflie_sim); false: wall time (hardware)" }
  - arg: { name: "pose_source", default: "tf", description: "tf: poses from /tf (crazyflie_sim); pose: from each /cfK/pose (the hardware server)" }
  - arg: { name: "stale_after_ms", default: "500", description: "the dead-man limit: the controllers' --stale-after-ms and the bridge's --cmd-timeout-ms (one value for both)" }
  - arg: { name: "startup_timeout_s", default: "60", description: "the bridge lands and fails if the plan, a pose or a controller's answer to step 0 is missing by then" }
  - arg: { name: "respawn", default: "true", description: "start a controller or density server again when it exits" }
  - arg: { name: "respawn_delay", default: "1.0", description: "seconds between such an exit and the new start" }
  - arg: { name: "viz", default: "false", description: "start swarm_viz (/swarm/markers for RViz)" }
  - arg: { name: "record", default: "", description: "the mission's run record (JSONL), '' = none" }
  - arg: { name: "report", default: "", description: "the flight report (JSON: altitudes, tracking errors, setpoint gaps, safety events), '' = none" }
  - let: { name: "robots", value: "$(scenario_robots $(var config) $(var scenario))" }
  - node:
      pkg: "coverage_swarm"
      exec: "task_allocator"
      name: "task_allocator"
      namespace: "/"
      args: "--config $(var config) --scenario $(var scenario) --regions $(var regions) --start $(var start)"
      ros_args: "--enclave /task_allocator"
      on_exit: shutdown
      param:
        - { name: "use_sim_time", value: "$(var sim)" }
  - for_each:
      var: "region"
      range: "1..$(var regions)"
      children:
        - node:
            pkg: "coverage_swarm"
            exec: "density_server"
            name: "density_server"
            namespace: "/region_$(var region)"
            args: "--region $(var region)"
            ros_args: "--enclave /region_$(var region)/density_server"
            respawn: "$(var respawn)"
            respawn_delay: "$(var respawn_delay)"
            param:
              - { name: "use_sim_time", value: "$(var sim)" }
  - for_each:
      var: "robot"
      range: "1..$(var robots)"
      children:
        - node:
            pkg: "coverage_swarm"
            exec: "coverage_controller"
            name: "coverage_controller"
            namespace: "/robot_$(var robot)"
            args: "--robot $(var robot) --stale-after-ms $(var stale_after_ms) --sync latest"
            ros_args: "--enclave /robot_$(var robot)/coverage_controller"
            respawn: "$(var respawn)"
            respawn_delay: "$(var respawn_delay)"
            param:
              - { name: "use_sim_time", value: "$(var sim)" }
  - node:
      pkg: "coverage_swarm"
      exec: "swarm_viz"
      name: "swarm_viz"
      namespace: "/"
      if: "$(var viz)"
      args: ""
      ros_args: "--enclave /swarm_viz"
      respawn: "$(var respawn)"
      respawn_delay: "$(var respawn_delay)"
      param:
        - { name: "use_sim_time", value: "$(var sim)" }
  - node:
      pkg: "coverage_swarm"
      exec: "crazyflie_bridge"
      name: "crazyflie_bridge"
      namespace: "/"
      args: "--config $(var config) --scenario $(var scenario) --regions $(var regions) --start $(var start) --crazyflies $(var crazyflies) --duration-s $(var duration) --pose-source $(var pose_source) --cmd-timeout-ms $(var stale_after_ms) --startup-timeout-s $(var startup_timeout_s) --record $(var record) --report $(var report)"
      ros_args: "--enclave /crazyflie_bridge"
      on_exit: shutdown
      param:
        - { name: "use_sim_time", value: "$(var sim)" }
