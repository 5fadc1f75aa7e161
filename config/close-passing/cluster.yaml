# Close passing (2 of 3): robots started in a tight cluster. The safety filter at its limit: the
# paper's Table 2 values (D = 0.15 m, γ = 10, 1 m/s per axis) with every robot starting 0.16–0.2 m
# from its neighbours, just outside D, so the barrier rows bind from the first step.
#   swarm experiment --config config/close-passing/cluster.yaml   # safety.md: min distance, binding rows
#
# The paper's clustered targets (80 grids toward the four corners) and homogeneous team; the six
# robots start as a hexagon of side 0.2 m at the field's centre, a 3 × 2 block at 0.17 m spacing
# near a corner, a row at 0.16 m spacing, or a hexagon near the bottom edge, and must fan out to
# ℓ = 3 or 4 regions.
field:
  min_m: [-0.5, -0.5]
  max_m: [19.5, 19.5]
  grid_size_m: 1.0

target_sets:
  clustered:
    clustered: { count: 80, seed: 12, spread_m: 2.0, corner_inset_m: 2.0 }

robot_sets:
  homogeneous: { radii_m: [2.11, 2.11, 2.11, 2.11, 2.11, 2.11] }

bases:
  explicit:
    - [[9.700, 9.500], [9.600, 9.673], [9.400, 9.673], [9.300, 9.500], [9.400, 9.327], [9.600, 9.327]]
    - [[2.00, 2.00], [2.17, 2.00], [2.34, 2.00], [2.00, 2.17], [2.17, 2.17], [2.34, 2.17]]
    - [[9.10, 9.5], [9.26, 9.5], [9.42, 9.5], [9.58, 9.5], [9.74, 9.5], [9.90, 9.5]]
    - [[9.673, 1.100], [9.500, 1.200], [9.327, 1.100], [9.327, 0.900], [9.500, 0.800], [9.673, 0.900]]

scenarios:
  - { name: cluster, targets: clustered, robots: homogeneous }

allocation:
  regions: 4                # ℓ for `swarm allocate` and the launch specs
  kmeans_seed: 28
  exhaustive_optimum: true
  maco: { ants: 10, iterations: 1000, initial_pheromone: 1.0, pheromone_strength: 1.0, evaporation: 0.2, alpha: 1.0, beta: 1.0, seed: 7 }

density: { floor: 0.3, gain: 0.433, sigma_m: 0.5, sensing_rate_per_s: 2.5, recovery_rate_per_s: 0.06, resolution_m: 0.125 }

control:
  approach_gain_per_s: 1.0
  cbf:
    collision_distance_m: 0.15  # D
    barrier_gain: 10.0          # γ
    max_speed_mps: 1.0          # bounds each axis: |u_x|, |u_y| ≤ 1 m/s, so a speed of up to √2 m/s

simulation: { dt_s: 0.02, duration_s: 30.0, record_interval_s: 0.1 }

experiment:
  regions: [3, 4]
