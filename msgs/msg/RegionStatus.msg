# Progress of coverage in one region at one simulation step. 68 bytes with a 5-character frame_id.

std_msgs/Header header
uint64 step
uint32 region_index  # 1-based

# Fraction of the region currently covered, 0..1.
float64 coverage_ratio
# Integral of the density raster over the region.
float64 density_integral
# Integral of the model (reference) density over the region.
float64 model_integral
