//! What `crazyflie_bridge` is started with: its options (the command line and the config's
//! `flight` section) and its ROS parameters.

use super::crazyflies;
use crate::cli::RosArgs;
use crate::driver::declare_params;
use crate::error::NodeError;
use crate::params::{plan_specs, ParamSpec, ParamTable};
use coverage_core::config::flight::FlightConfig;
use coverage_core::geom::Field;
use ros2_client::ParameterValue;
use std::path::PathBuf;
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
    declare_params(specs, &opts.ros)
}
