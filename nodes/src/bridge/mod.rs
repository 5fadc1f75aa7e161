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
pub mod options;
pub mod report;

pub use self::node::{BridgeInput, BridgeNode, Phase};
pub use self::options::{bridge_param_table, BridgeOptions, PoseSource, WORLD_FRAME};
pub use self::report::{report_json, BridgeOutcome};

use crate::driver::{drive, NodeDecl};
use crate::error::NodeError;
use crate::topics;
use ros2_client::Context;
use std::future::Future;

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
        report::write_text(path, &report_json(&out))?;
    }
    Ok(out)
}
