# One coverage region and the robots assigned to it. Published by the planner, one sample per
# region on one topic (region_index of region_count), normally latched (reliable, transient local).
# Serialized size: about 100 + 24 * (hull points + grid centres) + 36 * robots bytes
# (3,020 bytes for a 32-point hull, 80 grid centres and 6 robots).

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
