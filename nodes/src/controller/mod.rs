//! `coverage_controller` of robot N: on its patch of step k, its pose of step k and the swarm's
//! poses of step k, runs `coverage::control` and publishes `/robot_N/cmd_vel` stamped with the
//! pose's stamp, plus `/robot_N/controller_status` when its counters change and every
//! `status_every` steps. Needs no config file: region, teammates, radius and gains come from its
//! assignment (per-robot hardware facts given as parameters are checked against it).
//!
//! The logic is [`ControllerCore`] (no I/O, wall time passed in); this shell moves messages and
//! time. Where the positions come from ([`PoseSource`]): by default from the patch itself, which
//! carries the `/swarm/poses` sample the density server computed it from (one message per robot
//! and step, so one wake-up; no pose subscription at all). [`PoseSource::Swarm`] subscribes
//! `/swarm/poses`; [`PoseSource::Topic`] also subscribes `/robot_N/pose` for its own position, for
//! a robot localised by something that publishes only its own pose.

pub mod core;
pub mod input;
pub mod live;
pub mod node;

pub use self::core::{Accepted, ControllerCore, ControllerOutcome, ControllerOutput, GainOverrides, HardwareFacts};
pub use self::input::{ControllerInput, Reaction};
pub use self::node::ControllerNode;

use crate::cli::RosArgs;
use crate::driver::{declare_params, drive, NodeDecl};
use crate::error::NodeError;
use crate::params::{as_f64, as_i64, plan_specs, ParamSpec, ParamTable, Rule};
use crate::topics;
use coverage_core::coverage::ControllerParams;
use ros2_client::{Context, ParameterValue};
use std::future::Future;
use std::time::Duration;

/// Where a controller takes the robots' positions from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum PoseSource {
    /// `DensityPatch::robot_positions` (own = entry N): the patch is the only input of a step.
    #[default]
    Patch,
    /// `/swarm/poses` (own = entry N): one more subscription and delivery per step.
    Swarm,
    /// Own from `/robot_N/pose`, the others from `/swarm/poses` (for a robot whose own pose is
    /// published elsewhere).
    Topic,
}

/// When a controller answers a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum SyncPolicy {
    /// Step k once its own pose, the poses and the patch of step k have all arrived (lockstep:
    /// the DDS run equals the headless run).
    #[default]
    Step,
    /// Each new pose step k at once, with the newest patch of a step ≤ k no older than the
    /// staleness limit (real time: pose → cmd_vel is one hop, φ is one step old). Needs the
    /// positions from `/swarm/poses` or `/robot_N/pose`, not from the patch.
    Latest,
}

/// Steps between two ControllerStatus samples when no counter changed (1 s of sim time at 50 Hz).
pub const STATUS_EVERY: u64 = 50;

#[derive(Clone, Debug)]
pub struct ControllerOptions {
    /// Robot N, 1-based.
    pub robot: usize,
    /// Inputs older than this (wall time) → zero command once.
    pub stale_after: Duration,
    pub pose_source: PoseSource,
    pub sync: SyncPolicy,
    /// A ControllerStatus every this many steps (≥ 1), and whenever the fallback or stale count or
    /// `inside_region` changes.
    pub status_every: u64,
    pub ros: RosArgs,
}

impl ControllerOptions {
    /// Robot `robot` with the defaults (positions from the patch, status every [`STATUS_EVERY`] steps).
    pub fn new(robot: usize, stale_after: Duration) -> ControllerOptions {
        ControllerOptions {
            robot,
            stale_after,
            pose_source: PoseSource::default(),
            sync: SyncPolicy::default(),
            status_every: STATUS_EVERY,
            ros: RosArgs::default(),
        }
    }
}

/// The controller's ROS parameters: live gains and deadline; the robot id fixed; the hardware
/// facts and the plan learned from the assignment unless given at start (then checked).
pub fn controller_param_table(opts: &ControllerOptions) -> Result<ParamTable, NodeError> {
    let unset = || ParameterValue::Double(f64::NAN);
    let table2 = ControllerParams::default();
    let mut specs = vec![
        ParamSpec::live(
            "approach_gain_per_s",
            ParameterValue::Double(table2.approach_gain),
            Rule::positive_up_to(100.0),
            "γ_p of the approach law u = γ_p (c^j − p) outside the region, 1/s (the assignment's unless set at start)",
        ),
        ParamSpec::live(
            "barrier_gain",
            ParameterValue::Double(table2.cbf.barrier_gain),
            Rule::positive_up_to(1000.0),
            "γ of the CBF constraints (any γ > 0 keeps the safe set invariant), 1/s (the assignment's unless set at start)",
        ),
        ParamSpec::live(
            "stale_after_ms",
            ParameterValue::Integer(opts.stale_after.as_millis().min(i64::MAX as u128) as i64),
            Rule::Integer { min: 1, max: 600_000 },
            "wall time without own pose or patch before commanding zero, ms",
        ),
        ParamSpec::fixed("robot", ParameterValue::Integer(opts.robot as i64), "robot id N (1-based)"),
        ParamSpec::fixed("radius_m", unset(), "sensing radius R_i, m (checked against the assignment)"),
        ParamSpec::fixed(
            "collision_distance_m",
            unset(),
            "D of the CBF (every robot must agree on it; checked against the assignment)",
        ),
        ParamSpec::fixed(
            "max_speed_mps",
            unset(),
            "per-axis bound of the actuator box, m/s: |u_x|, |u_y| <= it, so a speed of up to sqrt(2) times it (swarm_sim clamps to the same value; checked against the assignment)",
        ),
    ];
    specs.extend(plan_specs());
    declare_params(specs, &opts.ros)
}

/// A double parameter's value if set (not the NaN placeholder).
fn given(table: &ParamTable, name: &str) -> Option<f64> {
    table.value(name).and_then(as_f64).filter(|v| !v.is_nan())
}

/// Runs robot `opts.robot`'s controller until `shutdown`.
pub async fn run_coverage_controller(
    ctx: &Context,
    opts: ControllerOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<ControllerOutcome, NodeError> {
    if opts.robot < 1 || opts.robot > u32::MAX as usize {
        return Err(NodeError::Usage(format!("--robot {}: must be ≥ 1", opts.robot)));
    }
    if opts.sync == SyncPolicy::Latest && opts.pose_source == PoseSource::Patch {
        return Err(NodeError::Usage(
            "--sync latest answers each pose as it arrives: it needs --pose-source swarm or topic, not patch".into(),
        ));
    }
    let table = controller_param_table(&opts)?;
    let stale_after = table
        .value("stale_after_ms")
        .and_then(as_i64)
        .map_or(opts.stale_after, |ms| Duration::from_millis(ms.max(1) as u64));
    let facts = HardwareFacts {
        radius_m: given(&table, "radius_m"),
        max_speed_mps: given(&table, "max_speed_mps"),
        collision_distance_m: given(&table, "collision_distance_m"),
    };
    // The assignment's gains unless the operator gave them at start.
    let start_gain = |name| given(&table, name).filter(|_| table.was_overridden(name));
    let gains = GainOverrides {
        approach_gain_per_s: start_gain("approach_gain_per_s"),
        barrier_gain: start_gain("barrier_gain"),
    };
    let core = ControllerCore::new(
        opts.robot as u32,
        opts.pose_source,
        opts.sync,
        opts.status_every,
        stale_after,
        facts,
        gains,
    );
    let decl = NodeDecl::new(&opts.ros, topics::controller_node_name(opts.robot), table);
    drive(ctx, decl, ControllerNode::new(core), shutdown).await
}
