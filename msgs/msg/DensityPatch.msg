# A robot's update of the density raster of its region, restricted to a window around the robot
# (its sensing disc). The raster of region region_index has cell (0,0) with lower-left corner at
# (origin_x, origin_y) in world coordinates and square cells of resolution_m; this patch covers
# raster cells ix0 .. ix0 + width - 1, iy0 .. iy0 + height - 1.
# values are float64 because the lockstep DDS run must equal the headless run to 1e-9.
# Serialized size: about 104 + 8 * width * height bytes, + 4 + 24 per robot position if any
# (48 x 48 window: 18,536 bytes; with 6 robot positions: 18,684 bytes).

std_msgs/Header header

# Simulation step the values belong to.
uint64 step
uint32 robot_id
uint32 region_index  # 1-based, like robot_id

# World coordinates of the lower-left corner of the region raster's cell (0,0), metres.
float64 origin_x
float64 origin_y
float64 resolution_m
# Size of the whole region raster in cells (columns, rows): with origin and resolution, the exact raster.
uint32 raster_nx
uint32 raster_ny

# Raster index of the patch's first cell (values[0]).
int32 ix0
int32 iy0
uint32 width
uint32 height

# Row-major: height rows of width values; values[r * width + c] is raster cell (ix0 + c, iy0 + r).
float64[] values

# Position of every robot (id order, world frame) at step: the /swarm/poses sample the patch was
# computed from, so a controller gets all its inputs of the step in this one message. Empty if the
# sender does not provide them.
geometry_msgs/Point[] robot_positions
