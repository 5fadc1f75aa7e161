# The paper's Section VI setup (Tables 1 and 2). Units are in the field names.
field:
  min_m: [-0.5, -0.5]
  max_m: [19.5, 19.5]
  grid_size_m: 1.0          # D_s

target_sets:
  uniform:                  # H^u: 80 of the 400 grids, uniformly at random
    uniform: { count: 80, seed: 178 }
  clustered:                # H^c: 80 grids clustered toward the four corners
    clustered: { count: 80, seed: 12, spread_m: 2.0, corner_inset_m: 2.0 }

robot_sets:                 # Table 1 (A = πR²: 14 m² each; 18 15 10 9 14 13 m²)
  homogeneous:   { radii_m: [2.11, 2.11, 2.11, 2.11, 2.11, 2.11] }
  heterogeneous: { radii_m: [2.39, 2.19, 1.78, 1.69, 2.11, 2.03] }

bases:                      # 50 seeded sets of base stations uniformly inside F
  random: { count: 50, seed: 2024 }

scenarios:
  - { name: uniform-homogeneous,     targets: uniform,   robots: homogeneous }
  - { name: clustered-homogeneous,   targets: clustered, robots: homogeneous }
  - { name: clustered-heterogeneous, targets: clustered, robots: heterogeneous }

allocation:
  regions: 3                # ℓ for `swarm allocate` and the launch specs
  kmeans_seed: 28
  exhaustive_optimum: true  # report the exact optimum of ε beside M-ACO (n ≤ 8)
  maco:                     # Table 2
    ants: 10
    iterations: 1000
    initial_pheromone: 1.0
    pheromone_strength: 1.0
    evaporation: 0.2
    alpha: 1.0
    beta: 1.0
    seed: 7

density:                    # Table 2; eq (5) and (6)
  floor: 0.3                # c_f
  gain: 0.433               # k (guideline bound 0.4335 for σ = 0.5, D_s = 1)
  sigma_m: 0.5              # Σ = σ² I
  sensing_rate_per_s: 2.5   # δ (decay under sensing)
  recovery_rate_per_s: 0.06 # δ̄ (recovery elsewhere)
  resolution_m: 0.125       # raster cell (see README: convergence study)

control:
  approach_gain_per_s: 1.0  # γ_p outside the region (not in Table 2)
  cbf:
    collision_distance_m: 0.15  # D
    barrier_gain: 10.0          # γ
    max_speed_mps: 1.0          # −u_lb = u_ub per axis: |u_x|, |u_y| ≤ 1 m/s, speeds up to √2 m/s

simulation:
  dt_s: 0.02
  duration_s: 120.0
  record_interval_s: 0.1

experiment:
  regions: [1, 2, 3, 4, 5, 6]
