//! Conversions between coverage-core values and messages (the only place where 0-based core
//! indices become 1-based wire ids), and the step ↔ stamp mapping.

use coverage_core::density::{Patch, RasterGeom};
use coverage_core::geom::{v2, Field, GridCell, Vec2};
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::DensityPatch;
use coverage_msgs::geometry_msgs::{Point, Pose, PoseArray, PoseStamped, Twist, TwistStamped};
use coverage_msgs::nav_msgs::{MapMetaData, OccupancyGrid};
use coverage_msgs::sensor_msgs::BatteryState;
use coverage_msgs::std_msgs::Header;
use std::time::Duration;

/// The frame every pose and command is expressed in.
pub const FRAME: &str = "world";

/// Simulation time of step k is k·dt, carried exactly as an integer number of nanoseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepClock {
    pub dt_ns: i64,
}

impl StepClock {
    /// `dt_s` must be a whole number of nanoseconds (20 ms is).
    pub fn new(dt_s: f64) -> Result<StepClock, ClockError> {
        let ns = dt_s * 1e9;
        if !(ns.is_finite() && ns >= 1.0 && (ns - ns.round()).abs() < 1e-6) {
            return Err(ClockError::NotWholeNanos(dt_s));
        }
        Ok(StepClock { dt_ns: ns.round() as i64 })
    }

    /// Stamp of step k.
    pub fn stamp(&self, k: u64) -> Time {
        Time::from_nanos(k as i64 * self.dt_ns)
    }

    /// Step of a stamp, if it is exactly one.
    pub fn step(&self, t: &Time) -> Option<u64> {
        if !t.is_normalized() {
            return None;
        }
        let n = t.to_nanos();
        (n >= 0 && n % self.dt_ns == 0).then(|| (n / self.dt_ns) as u64)
    }
}

/// Shortest period [`period_from_hz`] gives: tokio's intervals panic on a zero period.
pub const MIN_PERIOD: Duration = Duration::from_micros(1);

/// Longest period or duration [`period_from_hz`] and [`duration_from_secs`] give (one day):
/// far enough from `Instant + d` overflowing, long enough for any timer of the nodes.
pub const MAX_DURATION: Duration = Duration::from_secs(86_400);

/// The period of a rate, never panicking: `1 / hz` clamped to [`MIN_PERIOD`, `MAX_DURATION`];
/// a rate that is not a positive finite number (0 = off, NaN, a subnormal whose inverse is
/// infinite) gives [`MAX_DURATION`]. Equals `Duration::from_secs_f64(1.0 / hz)` inside the range.
pub fn period_from_hz(hz: f64) -> Duration {
    if !(hz.is_finite() && hz > 0.0) {
        return MAX_DURATION;
    }
    Duration::try_from_secs_f64(1.0 / hz).map_or(MAX_DURATION, |d| d.clamp(MIN_PERIOD, MAX_DURATION))
}

/// A duration in seconds, never panicking: clamped to [0, [`MAX_DURATION`]]; NaN gives 0.
/// Equals `Duration::from_secs_f64(s)` inside the range.
pub fn duration_from_secs(s: f64) -> Duration {
    if s.is_nan() || s <= 0.0 {
        return Duration::ZERO;
    }
    Duration::try_from_secs_f64(s).map_or(MAX_DURATION, |d| d.min(MAX_DURATION))
}

/// 1-based wire id of 0-based core index `i`.
pub fn id_of(i: usize) -> u32 {
    i as u32 + 1
}

/// 0-based core index of 1-based wire id `id` (None for 0).
pub fn index_of(id: u32) -> Option<usize> {
    (id >= 1).then(|| id as usize - 1)
}

pub fn point(p: Vec2) -> Point {
    Point::xy(p.x, p.y)
}

pub fn vec2(p: &Point) -> Vec2 {
    v2(p.x, p.y)
}

pub fn pose(p: Vec2) -> Pose {
    Pose { position: point(p), ..Pose::default() }
}

pub fn pose_stamped(p: Vec2, stamp: Time) -> PoseStamped {
    PoseStamped { header: Header::new(stamp, FRAME), pose: pose(p) }
}

pub fn pose_array(ps: &[Vec2], stamp: Time) -> PoseArray {
    PoseArray { header: Header::new(stamp, FRAME), poses: ps.iter().map(|p| pose(*p)).collect() }
}

/// `/robot_N/battery_state` of a battery holding `energy_j` (`landed`: at its base, charging):
/// `charge`, `capacity` and `design_capacity` in Ah at the model's nominal voltage, `current`
/// in A (negative while flying: the hover power alone, as the message is sent between steps),
/// `percentage` E/C, status CHARGING on the ground below C, FULL on the ground at C,
/// DISCHARGING in the air; LiPo, present; temperature and the cells unmeasured.
pub fn battery_state(
    model: &coverage_core::battery::BatteryModel,
    energy_j: f64,
    landed: bool,
    robot: usize,
    stamp: Time,
) -> BatteryState {
    let c = &model.cfg;
    let v = c.voltage_v;
    let ah = |j: f64| (j / 3600.0 / v) as f32;
    let full = energy_j >= c.capacity_j();
    let (status, current) = match (landed, full) {
        (true, true) => (BatteryState::POWER_SUPPLY_STATUS_FULL, 0.0),
        (true, false) => (BatteryState::POWER_SUPPLY_STATUS_CHARGING, c.charge_power_w / v),
        (false, _) => (BatteryState::POWER_SUPPLY_STATUS_DISCHARGING, -c.hover_power_w / v),
    };
    BatteryState {
        header: Header::new(stamp, format!("robot_{robot}")),
        voltage: v as f32,
        temperature: f32::NAN,
        current: current as f32,
        charge: ah(energy_j),
        capacity: ah(c.capacity_j()),
        design_capacity: ah(c.capacity_j()),
        percentage: (energy_j / c.capacity_j()).clamp(0.0, 1.0) as f32,
        power_supply_status: status,
        power_supply_health: BatteryState::POWER_SUPPLY_HEALTH_GOOD,
        power_supply_technology: BatteryState::POWER_SUPPLY_TECHNOLOGY_LIPO,
        present: true,
        cell_voltage: Vec::new(),
        cell_temperature: Vec::new(),
        location: format!("robot_{robot}"),
        serial_number: String::new(),
    }
}

pub fn twist_stamped(u: Vec2, stamp: Time) -> TwistStamped {
    TwistStamped { header: Header::new(stamp, FRAME), twist: Twist::planar(u.x, u.y, 0.0) }
}

/// The planar velocity of a command (linear x, y).
pub fn velocity(t: &TwistStamped) -> Vec2 {
    v2(t.twist.linear.x, t.twist.linear.y)
}

/// A density-server patch message for robot index `robot` of region index `region`.
pub fn patch_msg(p: &Patch, g: &RasterGeom, step: u64, stamp: Time, robot: usize, region: usize) -> DensityPatch {
    DensityPatch {
        header: Header::new(stamp, FRAME),
        step,
        robot_id: id_of(robot),
        region_index: id_of(region),
        origin_x: g.origin[0],
        origin_y: g.origin[1],
        resolution_m: g.res,
        raster_nx: g.nx.max(0) as u32,
        raster_ny: g.ny.max(0) as u32,
        ix0: p.ix0,
        iy0: p.iy0,
        width: p.width,
        height: p.height,
        values: p.values.clone(),
        robot_positions: Vec::new(),
    }
}

/// The raster geometry and patch a message carries, after checks beyond `validate()`:
/// raster size positive and within i32, window inside the raster (or empty).
pub fn patch_from_msg(m: &DensityPatch) -> Result<(RasterGeom, Patch), PatchError> {
    let (Ok(nx), Ok(ny)) = (i32::try_from(m.raster_nx), i32::try_from(m.raster_ny)) else {
        return Err(PatchError::RasterTooLarge);
    };
    if nx < 1 || ny < 1 {
        return Err(PatchError::EmptyRaster { nx, ny });
    }
    let g = RasterGeom { origin: [m.origin_x, m.origin_y], res: m.resolution_m, nx, ny };
    if m.width > 0 && m.height > 0 {
        let x1 = i64::from(m.ix0) + i64::from(m.width);
        let y1 = i64::from(m.iy0) + i64::from(m.height);
        if m.ix0 < 0 || m.iy0 < 0 || x1 > i64::from(nx) || y1 > i64::from(ny) {
            return Err(PatchError::WindowOutside { width: m.width, height: m.height, ix0: m.ix0, iy0: m.iy0, nx, ny });
        }
    }
    Ok((g, Patch { ix0: m.ix0, iy0: m.iy0, width: m.width, height: m.height, values: m.values.clone() }))
}

/// Why a sim step cannot be put on a ROS stamp.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ClockError {
    #[error("simulation.dt_s = {0} is not a whole number of nanoseconds")]
    NotWholeNanos(f64),
}

/// Why a density patch does not fit its raster.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PatchError {
    #[error("raster_nx/raster_ny exceed i32")]
    RasterTooLarge,
    #[error("raster size {nx}×{ny} is empty")]
    EmptyRaster { nx: i32, ny: i32 },
    #[error("window {width}×{height} at ({ix0}, {iy0}) is outside the {nx}×{ny} raster")]
    WindowOutside { width: u32, height: u32, ix0: i32, iy0: i32, nx: i32, ny: i32 },
}

/// Why a targets map does not fit the field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MapError {
    #[error("header.frame_id '{0}' is not '{FRAME}'")]
    Frame(String),
    #[error("info.width × info.height = {width} × {height}, expected the field's {nx} × {ny} grids")]
    Size { width: u32, height: u32, nx: i32, ny: i32 },
    #[error("info.resolution = {got} m, expected the grid size {grid_size} m")]
    Resolution { got: f32, grid_size: f64 },
    #[error("info.origin.position = ({}, {}, {}), expected the field's corner ({}, {}, 0)", got[0], got[1], got[2], corner[0], corner[1])]
    Origin { got: [f64; 3], corner: [f64; 2] },
    #[error("info.origin.orientation = ({}, {}, {}, {}) is not the identity (a rotated map)", .0[0], .0[1], .0[2], .0[3])]
    Rotated([f64; 4]),
    #[error("data has {got} cells, expected {nx} × {ny} = {}", (*nx).max(0) as usize * (*ny).max(0) as usize)]
    Cells { got: usize, nx: i32, ny: i32 },
    #[error("data[{index}] = {value} is outside -1..=100")]
    Value { index: usize, value: i8 },
    #[error("no targeted cell (value 100)")]
    NoTarget,
}

/// `/region_J/status` of region index `region` at step k: ζ^j with ∫φ and ∫φ̂ over H^j of the
/// state's φ (before the step's update).
pub fn region_status(
    state: &coverage_core::density::DensityState,
    region: usize,
    k: u64,
    stamp: Time,
) -> coverage_msgs::coverage_swarm_msgs::RegionStatus {
    let (a, b) = state.coverage_integrals();
    coverage_msgs::coverage_swarm_msgs::RegionStatus {
        header: Header::new(stamp, FRAME),
        step: k,
        region_index: id_of(region),
        coverage_ratio: coverage_core::world::zeta(&[(a, b)]).0,
        density_integral: a,
        model_integral: b,
    }
}

/// Positions of a pose array (x, y).
pub fn positions(a: &PoseArray) -> Vec<Vec2> {
    a.poses.iter().map(|p| v2(p.position.x, p.position.y)).collect()
}

/// The cell value of a targeted grid in a targets map (`/swarm/targets`).
pub const TARGETED: i8 = 100;

/// A targets map of `field`: one cell per grid square (row-major from the lower-left square),
/// [`TARGETED`] on `targets`, 0 elsewhere.
pub fn targets_map(field: &Field, targets: &[GridCell], stamp: Time) -> OccupancyGrid {
    let (nx, ny) = field.grid_dims();
    let mut data = vec![0i8; (nx.max(0) as usize) * (ny.max(0) as usize)];
    for g in targets.iter().filter(|g| field.contains_cell(**g)) {
        data[g.iy as usize * nx as usize + g.ix as usize] = TARGETED;
    }
    OccupancyGrid {
        header: Header::new(stamp, FRAME),
        info: MapMetaData {
            map_load_time: stamp,
            resolution: field.grid_size as f32,
            width: nx.max(0) as u32,
            height: ny.max(0) as u32,
            origin: pose(field.min),
        },
        data,
    }
}

/// The targeted grids of a targets map, checked against `field`: frame [`FRAME`], one cell per
/// grid square (width × height = the field's grids, resolution = its grid size, origin = its
/// lower-left corner, not rotated), every value in -1..=100, at least one [`TARGETED`] cell.
/// The error names what is wrong.
pub fn targets_of_map(m: &OccupancyGrid, field: &Field) -> Result<Vec<GridCell>, MapError> {
    let (nx, ny) = field.grid_dims();
    let i = &m.info;
    if m.header.frame_id != FRAME {
        return Err(MapError::Frame(m.header.frame_id.clone()));
    }
    if i64::from(i.width) != i64::from(nx) || i64::from(i.height) != i64::from(ny) {
        return Err(MapError::Size { width: i.width, height: i.height, nx, ny });
    }
    let res = f64::from(i.resolution);
    if !(res.is_finite() && (res - field.grid_size).abs() <= 1e-6 * field.grid_size) {
        return Err(MapError::Resolution { got: i.resolution, grid_size: field.grid_size });
    }
    let (o, q) = (&i.origin.position, &i.origin.orientation);
    let tol = 1e-6 * field.grid_size;
    if !((o.x - field.min.x).abs() <= tol && (o.y - field.min.y).abs() <= tol && o.z.abs() <= tol) {
        return Err(MapError::Origin { got: [o.x, o.y, o.z], corner: [field.min.x, field.min.y] });
    }
    if !(q.x.abs() <= 1e-9 && q.y.abs() <= 1e-9 && q.z.abs() <= 1e-9 && (q.w.abs() - 1.0).abs() <= 1e-9) {
        return Err(MapError::Rotated([q.x, q.y, q.z, q.w]));
    }
    let cells = nx.max(0) as usize * ny.max(0) as usize;
    if m.data.len() != cells {
        return Err(MapError::Cells { got: m.data.len(), nx, ny });
    }
    if let Some(k) = m.data.iter().position(|&v| !(-1..=100).contains(&v)) {
        return Err(MapError::Value { index: k, value: m.data[k] });
    }
    let targets: Vec<GridCell> = m
        .data
        .iter()
        .enumerate()
        .filter(|(_, &v)| v == TARGETED)
        .map(|(k, _)| GridCell { ix: (k % nx as usize) as i32, iy: (k / nx as usize) as i32 })
        .collect();
    if targets.is_empty() {
        return Err(MapError::NoTarget);
    }
    Ok(targets)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field() -> Field {
        Field { min: v2(-0.5, -0.5), max: v2(19.5, 9.5), grid_size: 1.0 }
    }

    #[test]
    fn a_targets_map_round_trips_in_map_order() {
        let f = field();
        let g = |ix, iy| GridCell { ix, iy };
        let m = targets_map(&f, &[g(3, 7), g(0, 0), g(19, 9)], Time::ZERO);
        assert_eq!((m.info.width, m.info.height, m.data.len()), (20, 10, 200));
        assert_eq!(m.data[7 * 20 + 3], 100);
        assert_eq!(targets_of_map(&m, &f).unwrap(), vec![g(0, 0), g(3, 7), g(19, 9)]);
        // -1 (unknown) and 0..=99 are not targeted.
        let mut u = m.clone();
        u.data[5] = -1;
        u.data[6] = 99;
        assert_eq!(targets_of_map(&u, &f).unwrap().len(), 3);
    }

    #[test]
    fn a_bad_targets_map_is_refused_naming_what_is_wrong() {
        let f = field();
        let good = targets_map(&f, &[GridCell { ix: 2, iy: 2 }], Time::ZERO);
        type Edit = fn(&mut OccupancyGrid);
        let cases: [(Edit, &str); 10] = [
            (|m| m.info.width = 19, "info.width × info.height = 19 × 10"),
            (|m| m.info.height = 11, "info.width × info.height = 20 × 11"),
            (|m| m.info.resolution = 0.5, "info.resolution = 0.5 m"),
            (|m| m.info.resolution = f32::NAN, "info.resolution = NaN m"),
            (|m| m.info.origin.position.x = 0.0, "info.origin.position = (0, -0.5, 0)"),
            (|m| m.info.origin.orientation.z = 1.0, "info.origin.orientation"),
            (|m| m.header.frame_id = "map".into(), "header.frame_id 'map' is not 'world'"),
            (|m| m.data.truncate(199), "data has 199 cells, expected 20 × 10 = 200"),
            (|m| m.data[4] = -2, "data[4] = -2 is outside -1..=100"),
            (|m| m.data.iter_mut().for_each(|v| *v = 0), "no targeted cell"),
        ];
        for (edit, why) in cases {
            let mut m = good.clone();
            edit(&mut m);
            let e = targets_of_map(&m, &f).unwrap_err();
            assert!(e.to_string().contains(why), "{e} (expected: {why})");
        }
        assert!(targets_of_map(&good, &f).is_ok());
    }

    #[test]
    fn step_stamps_are_exact_and_reversible() {
        let c = StepClock::new(0.02).unwrap();
        assert_eq!(c.dt_ns, 20_000_000);
        assert_eq!(c.stamp(0), Time::new(0, 0));
        assert_eq!(c.stamp(51), Time::new(1, 20_000_000));
        assert_eq!(c.stamp(6000), Time::new(120, 0));
        for k in [0u64, 1, 49, 50, 6000, 1_000_000] {
            assert_eq!(c.step(&c.stamp(k)), Some(k));
        }
        assert_eq!(c.step(&Time::new(0, 10_000_000)), None);
        assert_eq!(c.step(&Time::new(-1, 0)), None);
        assert_eq!(c.step(&Time::new(0, 1_000_000_000)), None);
        assert!(StepClock::new(1e-10).is_err());
        assert!(StepClock::new(f64::NAN).is_err());
        assert!(StepClock::new(1.0 / 3.0).is_err());
    }

    #[test]
    fn periods_and_durations_never_panic_and_stay_in_range() {
        assert_eq!(period_from_hz(50.0), Duration::from_millis(20));
        assert_eq!(period_from_hz(2.0), Duration::from_millis(500));
        assert_eq!(period_from_hz(0.5), Duration::from_secs(2));
        assert_eq!(duration_from_secs(60.0), Duration::from_secs(60));
        assert_eq!(duration_from_secs(0.25), Duration::from_millis(250));
        // The inputs that panicked `Duration::from_secs_f64` (period 1e300 s, inf, NaN, negative).
        for hz in [1e-300, 5e-324, 0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e-6, 1e300, f64::MAX] {
            let p = period_from_hz(hz);
            assert!(p >= MIN_PERIOD && p <= MAX_DURATION, "{hz} Hz → {p:?}");
        }
        assert_eq!(period_from_hz(1e-300), MAX_DURATION);
        assert_eq!(period_from_hz(f64::INFINITY), MAX_DURATION);
        assert_eq!(period_from_hz(1e300), MIN_PERIOD);
        for s in [1e300, f64::INFINITY, f64::MAX, 1e20] {
            assert_eq!(duration_from_secs(s), MAX_DURATION, "{s}");
        }
        for s in [f64::NAN, -1.0, f64::NEG_INFINITY, 0.0, -0.0] {
            assert_eq!(duration_from_secs(s), Duration::ZERO, "{s}");
        }
    }

    #[test]
    fn ids_are_one_based() {
        assert_eq!(id_of(0), 1);
        assert_eq!(index_of(1), Some(0));
        assert_eq!(index_of(0), None);
    }

    #[test]
    fn patch_round_trip_and_window_checks() {
        let g = RasterGeom { origin: [-0.5, 1.25], res: 0.1, nx: 40, ny: 30 };
        let p = Patch { ix0: 3, iy0: 4, width: 2, height: 3, values: vec![0.5, 0.25, 0.0, 1.0, 0.125, 0.75] };
        let m = patch_msg(&p, &g, 7, Time::new(0, 140_000_000), 2, 1);
        assert_eq!((m.robot_id, m.region_index, m.step), (3, 2, 7));
        let (g2, p2) = patch_from_msg(&m).unwrap();
        assert_eq!(g2, g);
        assert_eq!(p2, p);
        let mut bad = m.clone();
        bad.ix0 = 39;
        assert!(patch_from_msg(&bad).unwrap_err().to_string().contains("outside"));
        bad = m.clone();
        bad.raster_nx = 0;
        assert!(patch_from_msg(&bad).is_err());
        let empty = patch_msg(&Patch::default(), &g, 0, Time::ZERO, 0, 0);
        assert!(patch_from_msg(&empty).is_ok());
    }

    #[test]
    fn poses_and_twists() {
        let ps = [v2(1.0, -2.0), v2(0.1, 0.2)];
        let a = pose_array(&ps, Time::new(1, 0));
        assert_eq!(positions(&a), ps.to_vec());
        assert_eq!(a.header.frame_id, FRAME);
        let t = twist_stamped(v2(0.3, -0.7), Time::ZERO);
        assert_eq!(velocity(&t), v2(0.3, -0.7));
        assert_eq!(vec2(&pose_stamped(v2(3.0, 4.0), Time::ZERO).pose.position), v2(3.0, 4.0));
    }
}
