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

pub use self::core::{DensityCore, DensityOutcome, StepOutput, PATCH_LIMIT_BYTES};

use crate::cli::RosArgs;
use crate::error::NodeError;
use crate::inbox::{DropKind, Inbox};
use crate::params::{as_f64, learn_plan, plan_specs, ParamSpec, ParamTable, Rule};
use crate::ros::{fuse_shutdown, publish, RosNode};
use crate::topics;
use crate::viz;
use crate::window::{StepWindow, DEFAULT_MAX_AHEAD_STEPS, DEFAULT_RESYNC_AFTER};
use coverage_msgs::coverage_swarm_msgs::{DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_msgs::nav_msgs::OccupancyGrid;
use futures::StreamExt;
use ros2_client::{Context, ParameterValue, Publisher};
use std::collections::BTreeMap;
use std::future::Future;
use std::time::{Duration, Instant};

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
    let mut t = ParamTable::new(specs, opts.ros.use_sim_time);
    t.apply_overrides(&opts.ros.params)?;
    Ok(t)
}

/// Runs the density server of region `opts.region` until `shutdown`.
pub async fn run_density_server(
    ctx: &Context,
    mut opts: DensityOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<DensityOutcome, NodeError> {
    if opts.region < 1 || opts.region > u32::MAX as usize {
        return Err(NodeError::Usage(format!("--region {}: must be ≥ 1", opts.region)));
    }
    if !(opts.grid_rate_hz.is_finite() && opts.grid_rate_hz >= 0.0) {
        return Err(NodeError::Usage(format!("--grid-rate-hz {}: must be ≥ 0", opts.grid_rate_hz)));
    }
    let mut shutdown = fuse_shutdown(shutdown);
    let (ns, name) = opts.ros.node_name("/", &format!("density_server_{}", opts.region));
    let table = density_param_table(&opts)?;
    opts.grid_rate_hz = table.value("grid_rate_hz").and_then(as_f64).unwrap_or(opts.grid_rate_hz);
    let (mut node, mut param_rx) = RosNode::with_params(ctx, &ns, &name, &table)?;
    // Depth 64: every region's sample of a few plan versions (ℓ is not known before the first).
    let assign_sub =
        node.subscription::<RegionAssignment>(topics::ASSIGNMENTS, &topics::qos_of(topics::ASSIGNMENTS, 64))?;
    let poses_sub = node.subscription::<PoseArray>(topics::POSES, &topics::qos_of(topics::POSES, 1))?;
    let status_name = topics::region_status(opts.region);
    let status_pub = node.publisher::<RegionStatus>(&status_name, &topics::qos_of(&status_name, 1))?;
    let grid_name = topics::density_grid(opts.region);
    // Always created (the rate is live); nothing is built or sent while the rate is 0 or no one subscribes.
    let grid_pub = node.publisher::<OccupancyGrid>(&grid_name, &topics::qos_of(&grid_name, 1))?;
    let mut period = crate::conv::period_from_hz(opts.grid_rate_hz);
    let mut next_grid = Instant::now();
    let mut grid_factor = 1;
    let mut assign_stream = Box::pin(assign_sub.async_stream());
    let mut poses_stream = Box::pin(poses_sub.async_stream());

    let mut core = DensityCore::new(opts.region as u32, StepWindow::new(opts.max_ahead_steps, DEFAULT_RESYNC_AFTER));
    let mut inbox = Inbox::default();
    let mut patch_pubs: BTreeMap<u32, Publisher<DensityPatch>> = BTreeMap::new();
    let mut waiting = tokio::time::interval(Duration::from_secs(5));
    waiting.tick().await;

    loop {
        let poses: Option<PoseArray> = tokio::select! {
            _ = &mut shutdown => break,
            Some(u) = param_rx.recv() => {
                if let ("grid_rate_hz", Some(hz)) = (u.name.as_str(), as_f64(&u.value)) {
                    opts.grid_rate_hz = hz;
                    period = crate::conv::period_from_hz(hz);
                    next_grid = Instant::now();
                }
                None
            }
            Some(r) = assign_stream.next() => {
                let Some((a, _)) = inbox.accept(topics::ASSIGNMENTS, r) else { continue };
                match core.on_assignment(&a) {
                    Err((kind, why)) => { inbox.drop(topics::ASSIGNMENTS, kind, &why); None }
                    Ok(None) => None,
                    Ok(Some(ids)) => {
                        for id in ids {
                            if let std::collections::btree_map::Entry::Vacant(e) = patch_pubs.entry(id) {
                                let t = topics::density_patch(id as usize);
                                e.insert(node.publisher::<DensityPatch>(&t, &topics::qos_of(&t, 1))?);
                            }
                        }
                        learn_plan(&table, &node.node, &a);
                        table.learn(&node.node, "resolution_m", ParameterValue::Double(a.resolution_m));
                        if let Some(g) = core.geom() {
                            grid_factor = viz::grid_factor(g.nx, g.ny, viz::SAMPLE_LIMIT_BYTES);
                            if grid_factor > 1 {
                                log::info!("region {}: {}×{} raster: density grid downsampled by {grid_factor} to stay under {} B",
                                    opts.region, g.nx, g.ny, viz::SAMPLE_LIMIT_BYTES);
                            }
                        }
                        core.take_pending()
                    }
                }
            }
            Some(r) = poses_stream.next() => inbox.accept(topics::POSES, r).map(|(p, _)| p),
            _ = waiting.tick(), if core.assignment().is_none() => {
                log::info!("region {}: waiting for its assignment on {} (is task_allocator running on this ROS_DOMAIN_ID?)",
                    opts.region, topics::ASSIGNMENTS);
                None
            }
        };
        let Some(p) = poses else { continue };
        let out = match core.on_poses(p) {
            Err((kind, why)) => {
                inbox.drop(topics::POSES, kind, &why);
                continue;
            }
            Ok(None) => continue,
            Ok(Some(out)) => out,
        };
        for (id, m) in out.patches {
            if let Some(publ) = patch_pubs.get(&id) {
                publish(publ, m, "patch");
            }
        }
        if let Some(st) = out.status {
            publish(&status_pub, st, "status");
        }
        if out.replay || opts.grid_rate_hz <= 0.0 {
            continue;
        }
        let now = Instant::now();
        if now >= next_grid {
            next_grid = now.checked_add(period).unwrap_or(now + Duration::from_secs(86_400));
            if let (Some(state), Some(clock)) = (core.state(), core.clock()) {
                if node.node.subscription_count(&grid_name) > 0 {
                    publish(
                        &grid_pub,
                        viz::density_grid(state, clock.stamp(state.step_index()), grid_factor),
                        "density grid",
                    );
                    core.counters.grids += 1;
                }
            }
        }
    }
    let mut out = core.counters.clone();
    out.malformed = inbox.dropped_of_kind(DropKind::Undecodable) + inbox.dropped_of_kind(DropKind::Invalid);
    drop(assign_stream);
    drop(poses_stream);
    drop(patch_pubs);
    drop(status_pub);
    drop(grid_pub);
    drop(assign_sub);
    drop(poses_sub);
    node.shutdown().await;
    Ok(out)
}
