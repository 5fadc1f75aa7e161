//! `task_allocator`: runs layer 1 (prepare + allocate_start for the selected start) once and
//! publishes one latched RegionAssignment per region on `/swarm/region_assignments`
//! (reliable, transient-local, keep-last ℓ), then stays up so late joiners get them.
//!
//! With `adaptive.reallocation.enabled` in its config it also listens to every robot's
//! `/robot_N/controller_status` and to `/swarm/poses`, and publishes a new plan version when a
//! robot is lost or comes back ([`core::AllocatorCore`]). With or without it, a targets map on
//! `/swarm/targets` (`nav_msgs/msg/OccupancyGrid` on the field's grid, 100 = targeted) replaces
//! the targeted grids and publishes the next version; a bad map is dropped with a rate-limited
//! warning naming what is wrong.

pub mod core;
pub mod node;
pub mod report;

pub use self::core::{AllocatorInput, AllocatorOutcome};
pub use self::node::AllocatorNode;

use crate::cli::RosArgs;
use crate::driver::{declare_params, drive, NodeDecl};
use crate::error::NodeError;
use crate::params::{selection_specs, ParamSpec, ParamTable};
use crate::plan::Plan;
use crate::topics;
use ros2_client::{Context, ParameterValue};
use std::future::Future;

#[derive(Clone, Debug, Default)]
pub struct AllocatorOptions {
    pub ros: RosArgs,
}

/// The allocator's ROS parameters (all read-only: layer 1 is planned once, before deployment).
pub fn allocator_param_table(plan: &Plan, opts: &AllocatorOptions) -> Result<ParamTable, NodeError> {
    let a = &plan.selection.config.allocation;
    let int = |v: usize| ParameterValue::Integer(v.min(i64::MAX as usize) as i64);
    let mut specs = vec![
        ParamSpec::fixed("kmeans_seed", ParameterValue::Integer(a.kmeans_seed as i64), "K-means initial centroids"),
        ParamSpec::fixed("maco_seed", ParameterValue::Integer(a.maco.seed as i64), "M-ACO random seed"),
        ParamSpec::fixed("maco_ants", int(a.maco.ants), "N, ants per iteration"),
        ParamSpec::fixed("maco_iterations", int(a.maco.iterations), "M, iterations"),
        ParamSpec::fixed("maco_evaporation", ParameterValue::Double(a.maco.evaporation), "ρ"),
        ParamSpec::fixed(
            "exhaustive_optimum",
            ParameterValue::Boolean(a.exhaustive_optimum),
            "also compute the optimum",
        ),
    ];
    specs.extend(selection_specs(&plan.selection));
    declare_params(specs, &opts.ros)
}

/// Publishes the plan's assignments, re-plans as robots are lost, return or a targets map
/// arrives, until `shutdown`. With `use_sim_time` it starts at the first `/clock` sample (the
/// assignments carry its stamp).
pub async fn run_task_allocator(
    ctx: &Context,
    plan: &Plan,
    opts: AllocatorOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<AllocatorOutcome, NodeError> {
    // Layer 1 runs once before deployment: every parameter is read-only.
    let table = allocator_param_table(plan, &opts)?;
    let decl = NodeDecl::new(&opts.ros, topics::node_name(topics::TASK_ALLOCATOR_NODE), table);
    drive(ctx, decl, AllocatorNode::new(plan), shutdown).await
}
