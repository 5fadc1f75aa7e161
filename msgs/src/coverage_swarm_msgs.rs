//! `coverage_swarm_msgs`: the project's own interfaces. The `.msg` files (a colcon-buildable rosidl
//! package) are in this crate's `msg/` folder; these structs match them field for field.
//!
//! Expected serialized sizes (CDR payload plus 4-byte header, measured by `tests/sizes.rs`):
//! - [`RegionAssignment`]: ~390 B + 24 B per hull point + 28 B per grid centre + 36 B per robot
//!   (32-point hull, 80 grid centres, 6 robots: 3,612 B).
//! - [`DensityPatch`]: 104 B (with a 5-character frame_id) + 8 B per cell, + 4 + 24 B per robot
//!   position if any: a 48 × 48 window (R = 2.39 m at 0.1 m) is 18,536 B without positions and
//!   18,684 B with 6. Keep patches local: Fast DDS drops most ~1 MB samples (see the project's ROS 2
//!   notes). 64 KB allows at most ~8,000 cells (about 89 × 89).
//! - [`RegionStatus`] 68 B, [`ControllerStatus`] 116 B (5-character frame_id).

use serde::{Deserialize, Serialize};

use crate::geometry_msgs::Point;
use crate::std_msgs::Header;
use crate::validate::{finite, finite_all, nested, non_negative, positive, same_len, Validate, ValidationError};

/// One coverage region and the robots assigned to it.
///
/// Published by the planner, one sample per region on one topic (`region_index` of `region_count`),
/// meant to be latched (reliable, transient local) so late joiners get every region.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct RegionAssignment {
    pub header: Header,
    /// 1-based region number (the project's convention for ids on the wire): 1 ..= `region_count`.
    pub region_index: u32,
    pub region_count: u32,
    /// Convex hull of the region, counter-clockwise, without a repeated closing vertex (z = 0).
    /// `float64` points: `geometry_msgs/Polygon`'s `float32` would lose precision.
    pub hull: Vec<Point>,
    pub centroid: Point,
    pub area_m2: f64,
    /// Robots assigned to this region; `robot_ids`, `robot_radii_m` and `robot_bases` have equal
    /// lengths.
    pub robot_ids: Vec<u32>,
    /// Sensing radius of each robot, metres.
    pub robot_radii_m: Vec<f64>,
    /// Base (start/home) position of each robot.
    pub robot_bases: Vec<Point>,
    /// Centres of the region's coverage grid cells (edge `grid_size_m`).
    pub grid_centres: Vec<Point>,
    pub grid_size_m: f64,
    pub maco_efficiency: f64,
    /// NaN when the optimum was not computed.
    pub optimum_efficiency: f64,
    /// Scenario name of the plan (the same in every region's sample, as are the fields below up
    /// to the seeds, except `grid_indices`): a density server or controller needs nothing else.
    pub scenario: String,
    /// Base-station set, 0-based.
    pub start: u32,
    /// Version of the allocation (1 for the plan made at start).
    pub plan_version: u32,
    /// Team size n.
    pub robot_count: u32,
    /// Targeted grids m of the scenario.
    pub target_count: u32,
    /// 0-based indices of this region's grids in the scenario's target list, in `grid_centres` order.
    pub grid_indices: Vec<u32>,
    /// The field F = [`field_min`, `field_max`]; the density rasters are aligned to `field_min`.
    pub field_min: Point,
    pub field_max: Point,
    /// Simulation step, seconds.
    pub dt_s: f64,
    /// Steps between two recorded samples (the region status interval).
    pub record_every_steps: u32,
    /// Density model (eqs 5, 6): c_f, k, σ, δ, δ̄, raster cell.
    pub density_floor: f64,
    pub density_gain: f64,
    pub density_sigma_m: f64,
    pub sensing_rate_per_s: f64,
    pub recovery_rate_per_s: f64,
    pub resolution_m: f64,
    /// Controller: γ_p, D, γ, actuator box.
    pub approach_gain_per_s: f64,
    pub collision_distance_m: f64,
    pub barrier_gain: f64,
    pub max_speed_mps: f64,
    /// Seeds: targets, K-means, M-ACO, bases.
    pub targets_seed: u64,
    pub kmeans_seed: u64,
    pub maco_seed: u64,
    pub bases_seed: u64,
    /// Batteries (the allocator's `adaptive.battery`; `battery_capacity_wh` = 0: off, every
    /// battery field 0): C, P_hover, k_travel, E_reserve / C, P_charge, s, r, the pack voltage.
    pub battery_capacity_wh: f64,
    pub battery_hover_power_w: f64,
    pub battery_travel_energy_j_per_m: f64,
    pub battery_reserve_fraction: f64,
    pub battery_charge_power_w: f64,
    pub battery_initial_spread_fraction: f64,
    pub battery_landing_radius_m: f64,
    pub battery_voltage_v: f64,
}

/// A robot's update of its region's density raster, restricted to a window around the robot.
///
/// The raster of region `region_index` has cell (0,0) with its lower-left corner at
/// (`origin_x`, `origin_y`) (world coordinates) and square cells of `resolution_m`. The patch covers
/// raster cells `ix0 .. ix0 + width` × `iy0 .. iy0 + height`; `values` is row-major, `height` rows
/// of `width`: `values[r * width + c]` is raster cell (`ix0 + c`, `iy0 + r`). `float64` because the
/// lockstep DDS run must equal the headless run to 1e-9.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct DensityPatch {
    pub header: Header,
    /// Simulation step the values belong to.
    pub step: u64,
    pub robot_id: u32,
    pub region_index: u32,
    pub origin_x: f64,
    pub origin_y: f64,
    pub resolution_m: f64,
    /// Size of the whole region raster in cells (columns, rows), so a receiver can rebuild the
    /// exact raster geometry (origin, resolution, nx, ny).
    pub raster_nx: u32,
    pub raster_ny: u32,
    pub ix0: i32,
    pub iy0: i32,
    pub width: u32,
    pub height: u32,
    pub values: Vec<f64>,
    /// Position of every robot (id order) at `step`: the `/swarm/poses` sample the patch was
    /// computed from, so a controller needs no other input for the step. Empty if not provided.
    pub robot_positions: Vec<Point>,
}

/// Coverage progress of one region at one simulation step.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct RegionStatus {
    pub header: Header,
    pub step: u64,
    pub region_index: u32,
    /// Fraction of the region currently covered (0..1).
    pub coverage_ratio: f64,
    /// Integral of the density raster over the region.
    pub density_integral: f64,
    /// Integral of the model (reference) density over the region.
    pub model_integral: f64,
}

/// Health and bookkeeping of one robot's controller at one simulation step.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct ControllerStatus {
    pub header: Header,
    pub robot_id: u32,
    pub step: u64,
    /// Whether the robot is inside its assigned region.
    pub inside_region: bool,
    /// Density mass the controller works with (see the controller's documentation).
    pub mass: f64,
    /// Safety-filter solves over the steps before `step` (this step's command not counted yet).
    pub qp_solves: u64,
    /// Solves that failed and fell back to a safe command.
    pub qp_fallbacks: u64,
    /// Times an input was older than allowed.
    pub stale_events: u64,
    /// Age of the oldest input used in this step, seconds.
    pub input_age_s: f64,
    /// The rest of the safety filter's counts over the steps before `step` (as `qp_solves`).
    pub qp_clamped: u64,
    pub qp_solved: u64,
    pub qp_almost_solved: u64,
    pub qp_binding_rows_total: u64,
    pub qp_max_iterations: u32,
}

crate::ros_message!(RegionAssignment, "coverage_swarm_msgs", "RegionAssignment");
crate::ros_message!(DensityPatch, "coverage_swarm_msgs", "DensityPatch");
crate::ros_message!(RegionStatus, "coverage_swarm_msgs", "RegionStatus");
crate::ros_message!(ControllerStatus, "coverage_swarm_msgs", "ControllerStatus");

fn points_finite(field: &str, points: &[Point]) -> Result<(), ValidationError> {
    for (i, p) in points.iter().enumerate() {
        nested(&format!("{field}[{i}]"), p.validate())?;
    }
    Ok(())
}

/// Twice the signed area of a polygon given counter-clockwise (positive when CCW).
fn twice_signed_area(points: &[Point]) -> f64 {
    let n = points.len();
    (0..n)
        .map(|i| {
            let (a, b) = (points[i], points[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum()
}

impl RegionAssignment {
    /// Number of robots assigned (length of `robot_ids`).
    pub fn robot_count(&self) -> usize {
        self.robot_ids.len()
    }
}

impl Validate for RegionAssignment {
    /// Checks: stamp normalised; `1 <= region_index <= region_count` (1-based); hull of at least 3 finite points
    /// with positive signed area (counter-clockwise); finite centroid; `area_m2 >= 0`;
    /// `robot_ids`, `robot_radii_m`, `robot_bases` of equal length; radii > 0; finite bases and grid
    /// centres; `grid_size_m > 0`; `maco_efficiency` finite; `optimum_efficiency` finite or NaN.
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        if self.region_index == 0 || self.region_index > self.region_count {
            return Err(ValidationError::OutOfRange {
                field: "region_index".to_owned(),
                detail: format!("{} is not in 1..={} (1-based)", self.region_index, self.region_count),
            });
        }
        if self.hull.len() < 3 {
            return Err(ValidationError::TooShort { field: "hull".to_owned(), min: 3, actual: self.hull.len() });
        }
        points_finite("hull", &self.hull)?;
        let area2 = twice_signed_area(&self.hull);
        if area2.is_nan() || area2 <= 0.0 {
            return Err(ValidationError::OutOfRange {
                field: "hull".to_owned(),
                detail: format!("signed area {} is not positive (not counter-clockwise)", 0.5 * area2),
            });
        }
        nested("centroid", self.centroid.validate())?;
        non_negative("area_m2", self.area_m2)?;
        let n = self.robot_ids.len();
        same_len("robot_radii_m", n, self.robot_radii_m.len())?;
        same_len("robot_bases", n, self.robot_bases.len())?;
        for (i, &r) in self.robot_radii_m.iter().enumerate() {
            positive(&format!("robot_radii_m[{i}]"), r)?;
        }
        points_finite("robot_bases", &self.robot_bases)?;
        points_finite("grid_centres", &self.grid_centres)?;
        positive("grid_size_m", self.grid_size_m)?;
        finite("maco_efficiency", self.maco_efficiency)?;
        if self.optimum_efficiency.is_infinite() {
            return Err(ValidationError::NotFinite { field: "optimum_efficiency".to_owned() });
        }
        self.validate_plan()
    }
}

impl RegionAssignment {
    /// The plan fields: ids and indices in range, the field non-empty, every rate, gain and
    /// length positive (c_f and k may be 0; c_f ≤ 1 and k ≤ 1), robots within the team.
    fn validate_plan(&self) -> Result<(), ValidationError> {
        let n = self.robot_count;
        if n == 0 || self.robot_ids.iter().any(|&id| id == 0 || id > n) {
            return Err(ValidationError::OutOfRange {
                field: "robot_ids".to_owned(),
                detail: format!("{:?} must lie in 1..={n} (robot_count {n} ≥ 1)", self.robot_ids),
            });
        }
        if self.region_count > n {
            return Err(ValidationError::OutOfRange {
                field: "region_count".to_owned(),
                detail: format!("{} regions for {n} robots", self.region_count),
            });
        }
        same_len("grid_indices", self.grid_centres.len(), self.grid_indices.len())?;
        if let Some(g) = self.grid_indices.iter().find(|&&g| g >= self.target_count) {
            return Err(ValidationError::OutOfRange {
                field: "grid_indices".to_owned(),
                detail: format!("{g} is not below target_count {}", self.target_count),
            });
        }
        nested("field_min", self.field_min.validate())?;
        nested("field_max", self.field_max.validate())?;
        if !(self.field_min.x < self.field_max.x && self.field_min.y < self.field_max.y) {
            return Err(ValidationError::OutOfRange {
                field: "field_max".to_owned(),
                detail: "must exceed field_min in x and y".to_owned(),
            });
        }
        positive("dt_s", self.dt_s)?;
        if self.record_every_steps == 0 {
            return Err(ValidationError::OutOfRange {
                field: "record_every_steps".to_owned(),
                detail: "must be ≥ 1".into(),
            });
        }
        for (name, v) in [("density_floor", self.density_floor), ("density_gain", self.density_gain)] {
            non_negative(name, v)?;
            if v > 1.0 {
                return Err(ValidationError::OutOfRange { field: name.to_owned(), detail: format!("{v} > 1") });
            }
        }
        for (name, v) in [
            ("density_sigma_m", self.density_sigma_m),
            ("sensing_rate_per_s", self.sensing_rate_per_s),
            ("recovery_rate_per_s", self.recovery_rate_per_s),
            ("resolution_m", self.resolution_m),
            ("approach_gain_per_s", self.approach_gain_per_s),
            ("collision_distance_m", self.collision_distance_m),
            ("barrier_gain", self.barrier_gain),
            ("max_speed_mps", self.max_speed_mps),
        ] {
            positive(name, v)?;
        }
        self.validate_battery()
    }

    /// The battery fields: all 0 (off), or each in the range `adaptive.battery` allows.
    fn validate_battery(&self) -> Result<(), ValidationError> {
        let fields = [
            ("battery_capacity_wh", self.battery_capacity_wh),
            ("battery_hover_power_w", self.battery_hover_power_w),
            ("battery_travel_energy_j_per_m", self.battery_travel_energy_j_per_m),
            ("battery_reserve_fraction", self.battery_reserve_fraction),
            ("battery_charge_power_w", self.battery_charge_power_w),
            ("battery_initial_spread_fraction", self.battery_initial_spread_fraction),
            ("battery_landing_radius_m", self.battery_landing_radius_m),
            ("battery_voltage_v", self.battery_voltage_v),
        ];
        for (name, v) in fields {
            finite(name, v)?;
        }
        if self.battery_capacity_wh == 0.0 {
            return match fields.iter().find(|(_, v)| *v != 0.0) {
                Some((name, v)) => Err(ValidationError::OutOfRange {
                    field: (*name).to_owned(),
                    detail: format!("{v} with batteries off (battery_capacity_wh 0): must be 0"),
                }),
                None => Ok(()),
            };
        }
        let range = |name: &str, v: f64, ok: bool, want: &str| {
            if ok {
                Ok(())
            } else {
                Err(ValidationError::OutOfRange { field: name.to_owned(), detail: format!("{v}: must be {want}") })
            }
        };
        let c = self.battery_capacity_wh;
        range("battery_capacity_wh", c, c > 0.0 && c <= 1e6, "in (0, 1e6]")?;
        for (name, v) in [
            ("battery_hover_power_w", self.battery_hover_power_w),
            ("battery_charge_power_w", self.battery_charge_power_w),
            ("battery_voltage_v", self.battery_voltage_v),
        ] {
            positive(name, v)?;
        }
        non_negative("battery_travel_energy_j_per_m", self.battery_travel_energy_j_per_m)?;
        let r = self.battery_reserve_fraction;
        range("battery_reserve_fraction", r, r > 0.0 && r < 1.0, "in (0, 1)")?;
        let s = self.battery_initial_spread_fraction;
        range("battery_initial_spread_fraction", s, (0.0..1.0).contains(&s), "in [0, 1)")?;
        let l = self.battery_landing_radius_m;
        range("battery_landing_radius_m", l, l > 0.0 && l <= 1.0, "in (0, 1]")
    }
}

impl DensityPatch {
    /// Index into `values` of raster cell (`ix`, `iy`), if the patch covers it.
    pub fn index_of(&self, ix: i32, iy: i32) -> Option<usize> {
        let c = i64::from(ix) - i64::from(self.ix0);
        let r = i64::from(iy) - i64::from(self.iy0);
        if (0..i64::from(self.width)).contains(&c) && (0..i64::from(self.height)).contains(&r) {
            Some((r * i64::from(self.width) + c) as usize)
        } else {
            None
        }
    }

    /// Value at raster cell (`ix`, `iy`), if the patch covers it.
    pub fn get(&self, ix: i32, iy: i32) -> Option<f64> {
        self.index_of(ix, iy).and_then(|i| self.values.get(i).copied())
    }

    /// World coordinates of the centre of raster cell (`ix`, `iy`).
    pub fn cell_centre(&self, ix: i32, iy: i32) -> (f64, f64) {
        (
            self.origin_x + (f64::from(ix) + 0.5) * self.resolution_m,
            self.origin_y + (f64::from(iy) + 0.5) * self.resolution_m,
        )
    }
}

impl Validate for DensityPatch {
    /// Checks: stamp normalised; finite origin; `resolution_m > 0`;
    /// `values.len() == width * height`; every value finite; every robot position finite.
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        finite("origin_x", self.origin_x)?;
        finite("origin_y", self.origin_y)?;
        positive("resolution_m", self.resolution_m)?;
        let cells = u64::from(self.width) * u64::from(self.height);
        if self.values.len() as u64 != cells {
            return Err(ValidationError::Length {
                field: "values".to_owned(),
                expected: usize::try_from(cells).unwrap_or(usize::MAX),
                actual: self.values.len(),
            });
        }
        finite_all("values", &self.values)?;
        points_finite("robot_positions", &self.robot_positions)
    }
}

impl Validate for RegionStatus {
    /// Checks: stamp normalised; every number finite.
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        finite("coverage_ratio", self.coverage_ratio)?;
        finite("density_integral", self.density_integral)?;
        finite("model_integral", self.model_integral)
    }
}

impl Validate for ControllerStatus {
    /// Checks: stamp normalised; `mass` finite; `input_age_s` finite and >= 0.
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        finite("mass", self.mass)?;
        non_negative("input_age_s", self.input_age_s)
    }
}
