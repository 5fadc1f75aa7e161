//! `density_server` of region J: owns φ^j (eq 6) on the region raster. Needs no config file:
//! the region, its density model and its robots come from its assignment.
//!
//! The logic is [`DensityCore`] (no I/O); this shell moves its inputs (`/swarm/region_assignments`,
//! `/swarm/poses`) and outputs (`/robot_N/density_patch`, `/region_J/status`) and the wall-time
//! density grid for RViz: φ after the update as `/region_J/density_grid` (OccupancyGrid, transient
//! local, keep-last 1), throttled to `grid_rate_hz` and built only while a subscriber of the
//! topic is discovered (`Node::subscription_count`: `Publisher::get_subscription_count` logs an
//! error for a writer that never matched).

pub mod core;
pub mod grid;
pub mod node;

pub use self::core::DensityInput;
pub use self::core::{DensityCore, DensityOutcome, StepOutput, PATCH_LIMIT_BYTES};
pub use self::grid::GridSchedule;
pub use self::node::DensityNode;

use crate::cli::RosArgs;
use crate::driver::{declare_params, drive, NodeDecl};
use crate::error::NodeError;
use crate::params::{as_f64, plan_specs, ParamSpec, ParamTable, Rule};
use crate::topics;
use crate::window::{StepWindow, DEFAULT_MAX_AHEAD_STEPS, DEFAULT_RESYNC_AFTER};
use ros2_client::{Context, ParameterValue};
use std::future::Future;

#[derive(Clone, Debug)]
pub struct DensityOptions {
    /// Region J, 1-based.
    pub region: usize,
    /// `/region_J/density_grid` publications per second of wall time at most (0: none).
    pub grid_rate_hz: f64,
    /// Poses of a step more than this far ahead of the server's own are dropped.
    pub max_ahead_steps: u64,
    pub ros: RosArgs,
}

impl Default for DensityOptions {
    fn default() -> Self {
        DensityOptions {
            region: 0,
            grid_rate_hz: 2.0,
            max_ahead_steps: DEFAULT_MAX_AHEAD_STEPS,
            ros: RosArgs::default(),
        }
    }
}

/// The density server's ROS parameters: the grid rate is live; the rest is fixed at start or
/// learned from the assignment.
pub fn density_param_table(opts: &DensityOptions) -> Result<ParamTable, NodeError> {
    let mut specs = vec![
        ParamSpec::live(
            "grid_rate_hz",
            ParameterValue::Double(opts.grid_rate_hz),
            Rule::rate_hz_or_off(50.0),
            "/region_J/density_grid publish rate (wall clock), Hz; 0 = off",
        ),
        ParamSpec::fixed("region", ParameterValue::Integer(opts.region as i64), "region J (1-based)"),
        ParamSpec::fixed(
            "max_ahead_steps",
            ParameterValue::Integer(opts.max_ahead_steps.min(i64::MAX as u64) as i64),
            "poses more steps than this ahead of the server are dropped",
        ),
        ParamSpec::fixed("resolution_m", ParameterValue::Double(f64::NAN), "raster cell size, m (from the assignment)"),
    ];
    specs.extend(plan_specs());
    declare_params(specs, &opts.ros)
}

/// Runs the density server of region `opts.region` until `shutdown`.
pub async fn run_density_server(
    ctx: &Context,
    opts: DensityOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<DensityOutcome, NodeError> {
    if opts.region < 1 || opts.region > u32::MAX as usize {
        return Err(NodeError::Usage(format!("--region {}: must be ≥ 1", opts.region)));
    }
    if !(opts.grid_rate_hz.is_finite() && opts.grid_rate_hz >= 0.0) {
        return Err(NodeError::Usage(format!("--grid-rate-hz {}: must be ≥ 0", opts.grid_rate_hz)));
    }
    let table = density_param_table(&opts)?;
    let grid_rate_hz = table.value("grid_rate_hz").and_then(as_f64).unwrap_or(opts.grid_rate_hz);
    let core = DensityCore::new(opts.region as u32, StepWindow::new(opts.max_ahead_steps, DEFAULT_RESYNC_AFTER));
    let decl = NodeDecl::new(&opts.ros, topics::density_server_node(opts.region), table);
    let node = DensityNode::new(core, GridSchedule::new(grid_rate_hz).on_steps(opts.ros.use_sim_time));
    drive(ctx, decl, node, shutdown).await
}
