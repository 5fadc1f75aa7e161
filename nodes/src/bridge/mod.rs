//! `crazyflie_bridge`: the counterpart of `swarm_sim` for Crazyflies flown by Crazyswarm2
//! (hardware or its simulator `crazyflie_sim`). The allocator, density servers and controllers
//! run unchanged against it.
//!
//! In: the allocator's assignments; the robots' poses from `/tf` (the simulator) or each
//! `/cfK/pose` (the hardware server); each robot's `/robot_N/cmd_vel`; the statuses (for the
//! record). Out: `/swarm/poses` and `/robot_N/pose` on the step grid (stamp k·dt, as
//! `swarm_sim` in real time), and each robot's `/cfK/cmd_full_state` at the flight's setpoint
//! rate; at the end `/cfK/notify_setpoints_stop`. The mission's phases are [`node::Phase`],
//! the vehicles' [`flight::FlightPhase`].
//!
//! Robot N is the N-th enabled entry of Crazyswarm2's `crazyflies.yaml` ([`crazyflies`]).

pub mod crazyflies;
pub mod flight;
pub mod node;

pub use self::node::{BridgeInput, BridgeNode, Phase};

use crate::cli::RosArgs;
use crate::driver::{drive, NodeDecl};
use crate::error::NodeError;
use crate::params::{plan_specs, ParamSpec, ParamTable};
use crate::sim::SimOutcome;
use crate::topics;
use coverage_core::config::flight::FlightConfig;
use coverage_core::geom::Field;
use ros2_client::{Context, ParameterValue};
use serde::Serialize;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

/// Crazyswarm2's world frame.
pub const WORLD_FRAME: &str = "world";

/// Where the robots' poses come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PoseSource {
    /// `/tf` (`tf2_msgs/msg/TFMessage`, child frame = the Crazyflie's name): `crazyflie_sim`.
    Tf,
    /// `/cfK/pose` (`geometry_msgs/msg/PoseStamped`): Crazyswarm2's hardware server.
    Pose,
}

impl PoseSource {
    pub fn as_str(self) -> &'static str {
        match self {
            PoseSource::Tf => "tf",
            PoseSource::Pose => "pose",
        }
    }
}

#[derive(Clone, Debug)]
pub struct BridgeOptions {
    /// The enabled robots of `crazyflies.yaml`, robot 1 first.
    pub crazyflies: Vec<crazyflies::Crazyflie>,
    pub crazyflies_path: String,
    pub flight: FlightConfig,
    /// The mission's field (the geofence is it grown by the flight's margin).
    pub field: Field,
    /// D: robots in the air closer than this in 3-D are reported.
    pub collision_distance_m: f64,
    /// Coverage time, s (after the take-off).
    pub duration_s: f64,
    pub pose_source: PoseSource,
    /// Subscribe each `/cfK/status` (hardware): the battery monitor, and `/robot_N/battery_state`.
    pub battery_status: bool,
    pub world_frame: String,
    /// The dead-man limit: a robot whose latest command is older hovers (then lands after the
    /// flight's `hover_before_land_s`).
    pub cmd_timeout: Duration,
    pub startup_timeout: Duration,
    /// Take `/robot_N/cmd_vel` only from the writer of node `/robot_N/coverage_controller`.
    pub cmd_from_controller_only: bool,
    pub resend: Duration,
    pub progress: bool,
    /// The (scenario, ℓ, start) asked for: a plan that differs is refused.
    pub expect: Option<(String, usize, usize)>,
    /// Write the run record here (as `swarm_sim --record`).
    pub record: Option<PathBuf>,
    /// Write the flight report here (JSON).
    pub report: Option<PathBuf>,
    /// Set (by the first shutdown signal): every robot lands, then the node ends.
    pub land_request: Arc<AtomicBool>,
    pub ros: RosArgs,
}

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

/// crazyflie_bridge's ROS parameters (read-only: the plan's facts learned from the assignments,
/// and the flight's settings).
pub fn bridge_param_table(opts: &BridgeOptions) -> Result<ParamTable, NodeError> {
    let f = &opts.flight;
    let mut specs = vec![
        ParamSpec::fixed("duration_s", ParameterValue::Double(opts.duration_s), "coverage time after take-off, s"),
        ParamSpec::fixed(
            "cmd_timeout_ms",
            ParameterValue::Integer(opts.cmd_timeout.as_millis().min(i64::MAX as u128) as i64),
            "the dead-man limit: a robot whose cmd_vel is older hovers, then lands, ms",
        ),
        ParamSpec::fixed(
            "pose_source",
            ParameterValue::String(opts.pose_source.as_str().into()),
            "tf (crazyflie_sim) or pose (/cfK/pose of the hardware server)",
        ),
        ParamSpec::fixed("setpoint_rate_hz", ParameterValue::Double(f.setpoint_rate_hz), "cmd_full_state rate, Hz"),
        ParamSpec::fixed("crazyflies", ParameterValue::String(opts.crazyflies_path.clone()), "crazyflies.yaml"),
        ParamSpec::fixed(
            "cmd_from_controller_only",
            ParameterValue::Boolean(opts.cmd_from_controller_only),
            "take /robot_N/cmd_vel only from the writer of node /robot_N/coverage_controller (false: from any writer)",
        ),
    ];
    specs.extend(plan_specs());
    let mut t = ParamTable::new(specs, opts.ros.use_sim_time);
    t.apply_overrides(&opts.ros.params)?;
    Ok(t)
}

/// Flies the mission until every robot has landed (or `shutdown`: then it lands first, unless
/// shut down again), then writes the record and the report.
pub async fn run_crazyflie_bridge(
    ctx: &Context,
    mut opts: BridgeOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<BridgeOutcome, NodeError> {
    let table = bridge_param_table(&opts)?;
    opts.cmd_from_controller_only = table
        .value("cmd_from_controller_only")
        .and_then(crate::params::as_bool)
        .unwrap_or(opts.cmd_from_controller_only);
    let decl = NodeDecl::new(&opts.ros, topics::node_name(topics::CRAZYFLIE_BRIDGE_NODE), table);
    let (record, report) = (opts.record.clone(), opts.report.clone());
    let out = drive(ctx, decl, BridgeNode::new(opts), shutdown).await?;
    if let (Some(path), Some(sim)) = (&record, &out.sim) {
        crate::sim::write_record(path, &sim.record)?;
    }
    if let Some(path) = &report {
        write_text(path, &report_json(&out))?;
    }
    Ok(out)
}

fn write_text(path: &Path, text: &str) -> Result<(), NodeError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| NodeError::Run(format!("creating {}: {e}", dir.display())))?;
    }
    std::fs::write(path, text).map_err(|e| NodeError::Run(format!("writing {}: {e}", path.display())))?;
    log::info!("wrote the flight report to {}", path.display());
    Ok(())
}
