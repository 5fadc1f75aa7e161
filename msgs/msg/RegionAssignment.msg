# One coverage region and the robots assigned to it. Published by the planner, one sample per
# region on one topic (region_index of region_count), normally latched (reliable, transient local).
# Serialized size: about 390 + 24 * hull points + 28 * grid centres + 36 * robots bytes
# (3,612 bytes for a 32-point hull, 80 grid centres and 6 robots).

std_msgs/Header header

# Which region this is, 1-based: 1 <= region_index <= region_count.
uint32 region_index
uint32 region_count

# Region boundary: convex hull, counter-clockwise, no repeated closing vertex, z = 0.
# float64 points (geometry_msgs/Polygon's float32 would lose precision).
geometry_msgs/Point[] hull
geometry_msgs/Point centroid
float64 area_m2

# Robots assigned to the region: robot_ids, robot_radii_m and robot_bases have equal lengths.
uint32[] robot_ids
# Sensing radius of each robot, metres.
float64[] robot_radii_m
# Base (start/home) position of each robot.
geometry_msgs/Point[] robot_bases

# Centres of the region's coverage grid cells, cell edge grid_size_m.
geometry_msgs/Point[] grid_centres
float64 grid_size_m

# Efficiency of the MACO assignment and of the optimum (NaN when the optimum was not computed).
float64 maco_efficiency
float64 optimum_efficiency

# The layer-1 plan this region belongs to. The same in every region's sample, so that a density
# server or a controller needs nothing but its assignment (no config file).
string scenario
# Base-station set (0-based) and the version of the allocation (1 for the plan made at start).
uint32 start
uint32 plan_version
# Team size n and number of targeted grids m of the scenario.
uint32 robot_count
uint32 target_count
# 0-based indices of this region's grids in the scenario's list of m targeted grids, in the order
# of grid_centres.
uint32[] grid_indices
# The field F = [field_min, field_max] (z = 0); the density rasters are aligned to field_min.
geometry_msgs/Point field_min
geometry_msgs/Point field_max
# Simulation step and the steps between two recorded samples (the region status interval).
float64 dt_s
uint32 record_every_steps
# Density model (eqs 5 and 6): floor c_f, gain k, sigma, sensing rate, recovery rate, raster cell.
float64 density_floor
float64 density_gain
float64 density_sigma_m
float64 sensing_rate_per_s
float64 recovery_rate_per_s
float64 resolution_m
# Controller: approach gain outside the region, CBF collision distance D, barrier gain, actuator box.
float64 approach_gain_per_s
float64 collision_distance_m
float64 barrier_gain
float64 max_speed_mps
# Seeds of the run: targets, K-means, M-ACO, bases.
uint64 targets_seed
uint64 kmeans_seed
uint64 maco_seed
uint64 bases_seed
# Batteries: the allocator's adaptive.battery, which the controllers' return rule uses (no config
# file). battery_capacity_wh = 0: batteries off, and then every battery field is 0. Capacity C,
# hover power, energy per metre, reserve E_reserve / C, charging power, initial spread s, landing
# radius r, the pack's nominal voltage.
float64 battery_capacity_wh
float64 battery_hover_power_w
float64 battery_travel_energy_j_per_m
float64 battery_reserve_fraction
float64 battery_charge_power_w
float64 battery_initial_spread_fraction
float64 battery_landing_radius_m
float64 battery_voltage_v
