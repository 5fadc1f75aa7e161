# Demo: real time at 50 Hz for 30 s (watch /swarm/poses, /region_J/status; RViz: /swarm/markers).
#   swarm launch launch_specs/demo.yaml scenario:=uniform-homogeneous regions:=4 duration:=120
# The layout follows the config: one task_allocator, one density_server per region 1..ℓ (ℓ = regions,
# by default the config's allocation.regions), one coverage_controller per robot of the scenario,
# swarm_viz (viz:=false leaves it out), swarm_sim last. Each node kind is written once; its `args`
# line is the one place to change its flags. Only task_allocator and swarm_sim read the config: the
# others learn the plan from the assignments.
# Supervision: swarm_sim and task_allocator are on_exit: shutdown (the launch ends when either one
# exits, and fails unless that exit is 0); a controller, density server or swarm_viz that dies is
# started again respawn_delay later (respawn:=false leaves it dead) and rejoins the running mission.
# One dead-man limit: stale_after_ms is both the controllers' staleness limit and swarm_sim's
# command timeout, so a robot whose controller dies stops within it plus one step.
launch:
  - arg: { name: "config", default: "$(dirname)/../config/paper.yaml" }
  - arg: { name: "scenario", default: "clustered-heterogeneous", description: "a scenario of the config" }
  - arg: { name: "regions", default: "$(allocation_regions $(var config))", description: "ℓ (default: the config's allocation.regions)" }
  - arg: { name: "start", default: "0", description: "base-station set, 0-based" }
  - arg: { name: "duration", default: "30", description: "seconds" }
  - arg: { name: "viz", default: "true", description: "start swarm_viz (/swarm/markers for RViz)" }
  - arg: { name: "stale_after_ms", default: "500", description: "the dead-man limit: the controllers' --stale-after-ms and swarm_sim's --cmd-timeout-ms (one value for both)" }
  - arg: { name: "startup_timeout_s", default: "60", description: "swarm_sim fails if a robot or region has not answered step 0 by then" }
  - arg: { name: "respawn", default: "true", description: "start a controller, density server or swarm_viz again when it exits" }
  - arg: { name: "respawn_delay", default: "1.0", description: "seconds between such an exit and the new start" }
  - arg: { name: "sync", default: "step", description: "controllers' --sync: step (wait for the step's patch) or latest (answer each pose with the newest patch)" }
  - let: { name: "robots", value: "$(scenario_robots $(var config) $(var scenario))" }
  - arg: { name: "security", default: "false", description: "DDS Security: every node with its enclave of the keystore (ROS_SECURITY_*; needs a build with --features security)" }
  - arg: { name: "keystore", default: "$(dirname)/../out/keystore", description: "the keystore (swarm_keystore create-swarm)" }
  - arg: { name: "security_strategy", default: "Enforce", description: "Enforce: refuse to start without valid credentials; Permissive: start unsecured with a warning" }
  - arg: { name: "bag", default: "", description: "record the run into this rosbag2 (MCAP) directory, which must not exist ('' = off; docs/bags.md)" }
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
  - for_each:
      var: "robot"
      range: "1..$(var robots)"
      children:
        - node:
            pkg: "coverage_swarm"
            exec: "coverage_controller"
            name: "coverage_controller"
            namespace: "/robot_$(var robot)"
            args: "--robot $(var robot) --stale-after-ms $(var stale_after_ms) --sync $(var sync)"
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
      args: "--config $(var config) --scenario $(var scenario) --regions $(var regions) --start $(var start) --mode realtime --duration-s $(var duration) --startup-timeout-s $(var startup_timeout_s) --cmd-timeout-ms $(var stale_after_ms) --bag $(var bag)"
      ros_args: "--enclave /swarm_sim"
      on_exit: shutdown
