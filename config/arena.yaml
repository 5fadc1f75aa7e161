# A small indoor flight arena for Crazyflies (Crazyswarm2): a 3 m × 3 m field, three robots that
# take off from a row of pads, cover for 20 s at three altitudes and land. Edit it for your arena
# (docs/hardware.md); every value is checked when a node loads it.
#   swarm launch launch_specs/crazyswarm2.yaml config:=config/arena.yaml crazyflies:=config/crazyflies-arena.yaml
field:
  min_m: [-1.5, -1.5]
  max_m: [1.5, 1.5]
  grid_size_m: 0.5          # D_s: 6 × 6 grids

target_sets:
  arena:                    # 12 of the 36 grids, uniformly at random
    uniform: { count: 12, seed: 5 }

robot_sets:
  crazyflies: { radii_m: [0.6, 0.6, 0.6] }

bases:                      # the take-off pads: crazyflies.yaml's initial_position must match
  explicit:
    - [[-0.5, -1.2], [0.0, -1.2], [0.5, -1.2]]

scenarios:
  - { name: arena, targets: arena, robots: crazyflies }

allocation:
  regions: 2
  kmeans_seed: 28
  exhaustive_optimum: true
  maco: { ants: 10, iterations: 200, initial_pheromone: 1.0, pheromone_strength: 1.0, evaporation: 0.2, alpha: 1.0, beta: 1.0, seed: 7 }

density: { floor: 0.3, gain: 0.2, sigma_m: 0.25, sensing_rate_per_s: 2.5, recovery_rate_per_s: 0.06, resolution_m: 0.125 }

control:
  approach_gain_per_s: 1.0
  cbf:
    collision_distance_m: 0.25  # D: a Crazyflie 2.1 spans 0.13 m with its propellers
    barrier_gain: 5.0           # γ
    max_speed_mps: 0.3          # per axis

simulation: { dt_s: 0.05, duration_s: 20.0, record_interval_s: 0.1 }

experiment:
  regions: [2]

flight:
  altitude_m: 0.5           # robot 1; robots 2 and 3 one and two layers higher
  altitude_step_m: 0.25
  altitude_layers: 3
  takeoff_duration_s: 2.5
  land_duration_s: 2.5
  altitude_tolerance_m: 0.1 # Mellinger holds about 5 cm under its setpoint in crazyflie_sim
  altitude_timeout_s: 3.0
  setpoint_rate_hz: 50.0    # cmd_full_state per robot (the firmware levels a robot 500 ms after the last)
  leash_m: 0.2
  geofence_margin_m: 0.3
  max_altitude_m: 1.8
  pose_timeout_s: 0.5
  hover_before_land_s: 1.0
  yaw_rad: 0.0
