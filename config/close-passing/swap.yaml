# Close passing (1 of 3): bases swapped across the field. The safety filter at its limit: the
# paper's Table 2 values (D = 0.15 m, γ = 10, 1 m/s per axis) in a layout where robots must fly
# through each other.
#   swarm experiment --config config/close-passing/swap.yaml      # safety.md: min distance, binding rows
#
# Two regions at opposite sides of the field: a 6 × 10 block of grids on the left (60 m²) and a
# 3 × 5 block on the right (15 m²). The three large-disc robots (A = πR² ≈ 20 m² each) start at the
# right edge, the three small ones (≈ 5 m² each) at the left edge. M-ACO's ε rewards matching disc
# area to region area far more than short trips, so it sends the large robots to the left region
# and the small ones to the right (the exhaustive optimum agrees): both groups cross the whole field
# head on and meet near its middle. Each start shifts the robots' lateral offsets.
field:
  min_m: [-0.5, -0.5]
  max_m: [19.5, 19.5]
  grid_size_m: 1.0

target_sets:
  two-blocks:
    cells:
      [[1, 5], [2, 5], [3, 5], [4, 5], [5, 5], [6, 5], [1, 6], [2, 6], [3, 6], [4, 6],
      [5, 6], [6, 6], [1, 7], [2, 7], [3, 7], [4, 7], [5, 7], [6, 7], [1, 8], [2, 8],
      [3, 8], [4, 8], [5, 8], [6, 8], [1, 9], [2, 9], [3, 9], [4, 9], [5, 9], [6, 9],
      [1, 10], [2, 10], [3, 10], [4, 10], [5, 10], [6, 10], [1, 11], [2, 11], [3, 11], [4, 11],
      [5, 11], [6, 11], [1, 12], [2, 12], [3, 12], [4, 12], [5, 12], [6, 12], [1, 13], [2, 13],
      [3, 13], [4, 13], [5, 13], [6, 13], [1, 14], [2, 14], [3, 14], [4, 14], [5, 14], [6, 14],
      [14, 8], [15, 8], [16, 8], [14, 9], [15, 9], [16, 9], [14, 10], [15, 10], [16, 10], [14, 11],
      [15, 11], [16, 11], [14, 12], [15, 12], [16, 12]]

robot_sets:
  small-and-large: { radii_m: [1.26, 1.26, 1.26, 2.52, 2.52, 2.52] }

bases:                      # robots 1–3 small (left edge), 4–6 large (right edge)
  explicit:
    - [[0.0, 9.3], [0.0, 10.1], [0.0, 10.9], [19.0, 8.9], [19.0, 9.7], [19.0, 10.5]]
    - [[0.0, 9.0], [0.0, 10.0], [0.0, 11.0], [19.0, 9.0], [19.0, 10.0], [19.0, 11.0]]
    - [[0.5, 6.0], [0.0, 10.0], [0.5, 14.0], [18.5, 6.0], [19.0, 10.0], [18.5, 14.0]]
    - [[0.0, 9.8], [0.4, 10.0], [0.0, 10.2], [19.0, 9.8], [18.6, 10.0], [19.0, 10.2]]

scenarios:
  - { name: swap, targets: two-blocks, robots: small-and-large }

allocation:
  regions: 2                # ℓ for `swarm allocate` and the launch specs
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
  regions: [2]
