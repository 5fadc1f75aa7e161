# A paper run over DDS: every node a separate process, lockstep at full speed, with a run record.
#   swarm launch launch_specs/paper.yaml scenario:=uniform-homogeneous regions:=4 start:=2
# The layout follows the config: one task_allocator, one density_server per region 1..ℓ (ℓ = regions,
# by default the config's allocation.regions), one coverage_controller per robot of the scenario,
# swarm_viz (RViz markers; only with viz:=true), swarm_sim last. Each node kind is written once; its
# `args` line is the one place to change its flags. Only task_allocator and swarm_sim read the
# config: the others learn the plan from the assignments.
# Supervision: swarm_sim and task_allocator are on_exit: shutdown (the launch ends when swarm_sim
# finishes, and fails unless that exit is 0). A dead controller or density server stalls the
# lockstep run until swarm_sim's --lockstep-timeout-s fails it naming the node; respawn:=true
# starts such a node again instead. stale_after_ms is the controllers' staleness limit and
# swarm_sim's command timeout alike.
launch:
  - arg: { name: "config", default: "$(dirname)/../config/paper.yaml" }
  - arg: { name: "scenario", default: "clustered-heterogeneous", description: "a scenario of the config" }
  - arg: { name: "regions", default: "$(allocation_regions $(var config))", description: "ℓ (default: the config's allocation.regions)" }
  - arg: { name: "start", default: "0", description: "base-station set, 0-based" }
  - arg: { name: "duration", default: "120", description: "simulated seconds" }
  - arg: { name: "record", default: "out/dds/runs/$(var scenario).jsonl" }
  - arg: { name: "viz", default: "false", description: "start swarm_viz (/swarm/markers for RViz; costs lockstep speed)" }
  - arg: { name: "stale_after_ms", default: "2000", description: "the dead-man limit: the controllers' --stale-after-ms and swarm_sim's --cmd-timeout-ms (one value for both)" }
  - arg: { name: "respawn", default: "false", description: "start a controller, density server or swarm_viz again when it exits (the run record then differs from the headless run)" }
  - arg: { name: "respawn_delay", default: "1.0", description: "seconds between such an exit and the new start" }
  - arg: { name: "clock_every", default: "5", description: "steps per /clock sample: 5 = 10 Hz of sim time (each sample reaches every node; 1 = every step)" }
  - let: { name: "robots", value: "$(scenario_robots $(var config) $(var scenario))" }
  - arg: { name: "security", default: "false", description: "DDS Security: every node with its enclave of the keystore (ROS_SECURITY_*; needs a build with --features security)" }
  - arg: { name: "keystore", default: "$(dirname)/../out/keystore", description: "the keystore (swarm_keystore create-swarm)" }
  - arg: { name: "security_strategy", default: "Enforce", description: "Enforce: refuse to start without valid credentials; Permissive: start unsecured with a warning" }
  - arg: { name: "bag", default: "", description: "record the run into this rosbag2 (MCAP) directory, which must not exist ('' = off; docs/bags.md)" }
  - arg: { name: "use_sim_time", default: "false", description: "task_allocator and the density servers on swarm_sim's /clock: with bag:=, two runs of one plan give byte-identical bags" }
  - group:
      if: "$(var security)"
      scoped: false
      children:
        - set_env: { name: "ROS_SECURITY_ENABLE", value: "true" }
        - set_env: { name: "ROS_SECURITY_KEYSTORE", value: "$(var keystore)" }
        - set_env: { name: "ROS_SECURITY_STRATEGY", value: "$(var security_strategy)" }
  - node:
      pkg: "coverage_swarm"
      exec: "task_allocator"
      name: "task_allocator"
      namespace: "/"
      args: "--config $(var config) --scenario $(var scenario) --regions $(var regions) --start $(var start)"
      ros_args: "--enclave /task_allocator"
      on_exit: shutdown
      param:
        - { name: "use_sim_time", value: "$(var use_sim_time)" }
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
              - { name: "use_sim_time", value: "$(var use_sim_time)" }
  - for_each:
      var: "robot"
      range: "1..$(var robots)"
      children:
        - node:
            pkg: "coverage_swarm"
            exec: "coverage_controller"
            name: "coverage_controller"
            namespace: "/robot_$(var robot)"
            args: "--robot $(var robot) --stale-after-ms $(var stale_after_ms)"
            ros_args: "--enclave /robot_$(var robot)/coverage_controller"
            respawn: "$(var respawn)"
            respawn_delay: "$(var respawn_delay)"
            param:
              - { name: "use_sim_time", value: false }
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
  - node:
      pkg: "coverage_swarm"
      exec: "swarm_sim"
      name: "swarm_sim"
      namespace: "/"
      args: "--config $(var config) --scenario $(var scenario) --regions $(var regions) --start $(var start) --mode lockstep --duration-s $(var duration) --cmd-timeout-ms $(var stale_after_ms) --record $(var record) --clock-every $(var clock_every) --bag $(var bag)"
      ros_args: "--enclave /swarm_sim"
      on_exit: shutdown
