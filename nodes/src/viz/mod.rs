//! RViz topics: each region's φ as a `nav_msgs/OccupancyGrid` (published by `density_server`) and
//! the `swarm_viz` node's `visualization_msgs/MarkerArray` on `/swarm/markers`.
//!
//! The builders ([`markers`]) are pure. The node ([`node::VizNode`]) subscribes the assignments
//! and a sampled `/swarm/poses`, keeps the robots' recent positions, and at `rate_hz` publishes
//! one MarkerArray — built only while a subscriber of the topic is discovered
//! (`Node::subscription_count`, a look-up in the participant's discovery data; ros2-client's
//! per-writer `Publisher::get_subscription_count` logs an error until the first match).

pub mod core;
pub mod markers;
pub mod node;

pub use self::core::{VizCore, VizEvent, VizOutcome};
pub use self::markers::*;
pub use self::node::VizNode;

use crate::cli::RosArgs;
use crate::driver::{declare_params, drive, NodeDecl};
use crate::error::NodeError;
use crate::params::{as_f64, plan_specs, ParamSpec, ParamTable, Rule};
use crate::topics;
use ros2_client::{Context, ParameterValue};
use std::future::Future;

#[derive(Clone, Debug)]
pub struct VizOptions {
    /// MarkerArray publications per second of the node's clock.
    pub rate_hz: f64,
    /// Length of the trajectories (sim seconds).
    pub trail_s: f64,
    pub ros: RosArgs,
}

impl Default for VizOptions {
    fn default() -> Self {
        VizOptions { rate_hz: 5.0, trail_s: 20.0, ros: RosArgs::default() }
    }
}

/// swarm_viz's ROS parameters: the marker rate is live, the trail length is read-only.
pub fn viz_param_table(opts: &VizOptions) -> Result<ParamTable, NodeError> {
    let mut specs = vec![
        ParamSpec::live(
            "rate_hz",
            ParameterValue::Double(opts.rate_hz),
            Rule::rate_hz(50.0),
            "/swarm/markers publish rate (wall clock), Hz",
        ),
        ParamSpec::fixed_in(
            "trail_s",
            ParameterValue::Double(opts.trail_s),
            Rule::positive_up_to(3600.0),
            "trajectory length, sim s",
        ),
    ];
    specs.extend(plan_specs());
    declare_params(specs, &opts.ros)
}

/// Runs `swarm_viz` until `shutdown`.
pub async fn run_swarm_viz(
    ctx: &Context,
    opts: VizOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<VizOutcome, NodeError> {
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !(positive(opts.rate_hz) && positive(opts.trail_s)) {
        return Err(NodeError::Usage(format!(
            "--rate-hz {} / --trail-s {}: must be positive numbers",
            opts.rate_hz, opts.trail_s
        )));
    }
    let table = viz_param_table(&opts)?;
    let rate_hz = table.value("rate_hz").and_then(as_f64).unwrap_or(opts.rate_hz);
    let trail_s = table.value("trail_s").and_then(as_f64).unwrap_or(opts.trail_s);
    let decl = NodeDecl::new(&opts.ros, topics::node_name(topics::SWARM_VIZ_NODE), table);
    drive(ctx, decl, VizNode::new(rate_hz, trail_s), shutdown).await
}
