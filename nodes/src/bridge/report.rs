//! What a flight produced, and the flight report (`--report`, JSON) made of it.

use super::flight;
use crate::error::NodeError;
use crate::sim::SimOutcome;
use serde::Serialize;
use std::path::Path;

/// What a flight produced.
#[derive(Clone, Debug)]
pub struct BridgeOutcome {
    /// The mission's record, once step 0 went out.
    pub sim: Option<SimOutcome>,
    pub robots: Vec<flight::RobotReport>,
    pub min_distance_3d_m: f64,
    /// Setpoint ticks with a pair in the air closer than D in 3-D.
    pub too_close_ticks: u64,
    pub dropped: u64,
    /// Why the mission did not go as planned (it still landed).
    pub failure: Option<String>,
    /// Every robot landed and the streams were stopped.
    pub completed: bool,
}

/// The flight report, as `--report` writes it.
#[derive(Serialize)]
struct Report<'a> {
    completed: bool,
    failure: &'a Option<String>,
    /// Coverage steps flown, and whether the mission's duration was reached.
    steps: u64,
    covered_full_duration: bool,
    min_distance_3d_m: f64,
    min_distance_2d_m: f64,
    too_close_ticks: u64,
    dropped_samples: u64,
    cmd_timeouts: u64,
    robots: Vec<RobotJson<'a>>,
    /// ζ(t) as recorded (t, ζ).
    zeta: Vec<(f64, f64)>,
}

#[derive(Serialize)]
struct RobotJson<'a> {
    name: &'a str,
    altitude_m: f64,
    took_off: bool,
    left_out: bool,
    tracking_max_m: f64,
    tracking_mean_m: f64,
    cover_z_min_m: f64,
    cover_z_max_m: f64,
    max_setpoint_gap_s: f64,
    setpoints: u64,
    hovers: &'a [String],
    final_z_m: f64,
    battery_min_v: Option<f64>,
}

fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        0.0
    }
}

/// The flight report as JSON text.
pub fn report_json(o: &BridgeOutcome) -> String {
    let robots = o
        .robots
        .iter()
        .map(|r| RobotJson {
            name: &r.name,
            altitude_m: r.altitude_m,
            took_off: r.took_off,
            left_out: r.left_out,
            tracking_max_m: r.tracking_max_m,
            tracking_mean_m: if r.tracking_samples > 0 { r.tracking_sum_m / r.tracking_samples as f64 } else { 0.0 },
            cover_z_min_m: finite_or_zero(r.cover_z_min_m),
            cover_z_max_m: finite_or_zero(r.cover_z_max_m),
            max_setpoint_gap_s: r.max_setpoint_gap_s,
            setpoints: r.setpoints,
            hovers: &r.hovers,
            final_z_m: r.final_z_m,
            battery_min_v: r.battery_min_v.is_finite().then_some(r.battery_min_v),
        })
        .collect();
    let (steps, full, d2, timeouts, zeta) = match &o.sim {
        Some(s) => (
            s.steps,
            s.completed,
            s.record.min_distance_m,
            s.cmd_timeouts,
            s.record.samples.t_s.iter().copied().zip(s.record.samples.zeta.iter().copied()).collect(),
        ),
        None => (0, false, f64::NAN, 0, Vec::new()),
    };
    let r = Report {
        completed: o.completed,
        failure: &o.failure,
        steps,
        covered_full_duration: full,
        min_distance_3d_m: finite_or_zero(o.min_distance_3d_m),
        min_distance_2d_m: finite_or_zero(d2),
        too_close_ticks: o.too_close_ticks,
        dropped_samples: o.dropped,
        cmd_timeouts: timeouts,
        robots,
        zeta,
    };
    serde_json::to_string_pretty(&r).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

pub fn write_text(path: &Path, text: &str) -> Result<(), NodeError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| NodeError::Run(format!("creating {}: {e}", dir.display())))?;
    }
    std::fs::write(path, text).map_err(|e| NodeError::Run(format!("writing {}: {e}", path.display())))?;
    log::info!("wrote the flight report to {}", path.display());
    Ok(())
}
