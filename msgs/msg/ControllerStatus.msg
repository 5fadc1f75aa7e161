# Health and bookkeeping of one robot's controller at one simulation step. 84 bytes with a 5-character frame_id.

std_msgs/Header header
uint32 robot_id
uint64 step

# Whether the robot is inside its assigned region.
bool inside_region
# Density mass the controller works with (see the controller's documentation).
float64 mass

# Safety-filter QP statistics since start: solves, and times the solver failed and a fallback
# command was used.
uint64 qp_solves
uint64 qp_fallbacks
# Times the controller's inputs (density / neighbour state) were older than allowed.
uint64 stale_events
# Age of the oldest input used in this step, seconds.
float64 input_age_s
