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

use crate::cli::RosArgs;
use crate::error::NodeError;
use crate::params::{selection_specs, ParamSpec, ParamTable};
use crate::plan::Plan;
use crate::ros::{fuse_shutdown, NodeClock, RosNode};
use crate::topics::{self, ASSIGNMENTS as ASSIGNMENTS_TOPIC};
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use coverage_msgs::rosgraph_msgs::Clock;
use futures::StreamExt;
use ros2_client::{Context, ParameterValue};
use std::future::Future;

#[derive(Clone, Debug, Default)]
pub struct AllocatorOptions {
    pub ros: RosArgs,
}

/// What the allocator published.
#[derive(Clone, Debug)]
pub struct AllocatorOutcome {
    /// The samples of the newest version.
    pub assignments: Vec<RegionAssignment>,
    /// The online part's counters.
    pub counters: core::AllocatorCounters,
    /// Targets maps dropped (undecodable or refused; each warned about, rate-limited).
    pub maps_dropped: u64,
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
    let mut t = ParamTable::new(specs, opts.ros.use_sim_time);
    t.apply_overrides(&opts.ros.params)?;
    Ok(t)
}

/// Publishes the plan's assignments and waits for `shutdown`.
pub async fn run_task_allocator(
    ctx: &Context,
    plan: &Plan,
    opts: AllocatorOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<AllocatorOutcome, NodeError> {
    let mut shutdown = fuse_shutdown(shutdown);
    let (ns, name) = opts.ros.node_name("/", "task_allocator");
    let table = allocator_param_table(plan, &opts)?;
    // Layer 1 runs once before deployment: every parameter is read-only.
    let (mut node, _param_rx) = RosNode::with_params(ctx, &ns, &name, &table)?;
    let l = plan.l();
    let publisher = node.publisher::<RegionAssignment>(ASSIGNMENTS_TOPIC, &topics::qos_of(ASSIGNMENTS_TOPIC, l))?;
    let mut clock = NodeClock { use_sim_time: opts.ros.use_sim_time, latest_clock: None };
    let clock_sub = if clock.use_sim_time {
        Some(node.subscription::<Clock>(topics::CLOCK, &topics::qos_of(topics::CLOCK, l))?)
    } else {
        None
    };
    let layer1 = plan.layer1();
    let mut stopped = false;
    if let Some(sub) = &clock_sub {
        // use_sim_time: stamp the assignments with the first /clock sample.
        log::info!("use_sim_time: waiting for /clock before publishing the assignments");
        let mut st = Box::pin(sub.async_stream());
        loop {
            tokio::select! {
                _ = &mut shutdown => { stopped = true; break },
                Some(r) = st.next() => if let Ok((c, _)) = r { clock.latest_clock = Some(c.clock); break },
            }
        }
    }
    let msgs = crate::assignment::assignment_messages(&layer1, clock.now());
    for m in &msgs {
        log::info!(
            "region {}/{}: robots {:?}, area {:.2} m², ε(M-ACO) = {:.4}",
            m.region_index,
            m.region_count,
            m.robot_ids,
            m.area_m2,
            m.maco_efficiency
        );
        publisher.publish(m.clone()).map_err(|e| NodeError::Run(format!("publishing the assignment: {e:?}")))?;
    }
    let mut out = AllocatorOutcome { assignments: msgs, counters: Default::default(), maps_dropped: 0 };
    if !stopped {
        out = adapt(&mut node, plan, &publisher, &clock, out.assignments, &mut shutdown).await?;
    }
    drop(clock_sub);
    drop(publisher);
    node.shutdown().await;
    Ok(out)
}

/// The online part: statuses (with `adaptive.reallocation`), poses and targets maps in, a new
/// plan version out when membership or the targets change.
async fn adapt(
    node: &mut RosNode,
    plan: &Plan,
    publisher: &ros2_client::Publisher<RegionAssignment>,
    clock: &NodeClock,
    mut msgs: Vec<RegionAssignment>,
    shutdown: &mut (impl Future<Output = ()> + Unpin),
) -> Result<AllocatorOutcome, NodeError> {
    use coverage_msgs::coverage_swarm_msgs::ControllerStatus;
    use coverage_msgs::geometry_msgs::PoseArray;
    use coverage_msgs::nav_msgs::OccupancyGrid;
    use futures::stream::select_all;
    enum Ev<S, P, M> {
        Status(S),
        Poses(P),
        Map(M),
    }
    let n = plan.selection.robots;
    let cfg = &plan.selection.config.adaptive.reallocation;
    let q = topics::qos_of(topics::POSES, 1);
    let names: Vec<String> = if cfg.enabled { (1..=n).map(topics::controller_status).collect() } else { Vec::new() };
    let subs = names.iter().map(|t| node.subscription::<ControllerStatus>(t, &q)).collect::<Result<Vec<_>, _>>()?;
    let poses_sub = node.subscription::<PoseArray>(topics::POSES, &q)?;
    let map_sub = node.subscription::<OccupancyGrid>(topics::TARGETS, &topics::qos_of(topics::TARGETS, 1))?;
    let mut core = core::AllocatorCore::new(plan, std::time::Instant::now());
    if cfg.enabled {
        log::info!(
            "adaptive re-allocation on: a robot silent for {} s is lost, one heard for {} s is back, at most one change per {} s",
            cfg.lost_after_s,
            cfg.rejoin_after_s,
            cfg.min_interval_s
        );
    }
    log::info!("a targets map on {} replaces the targeted grids", topics::TARGETS);
    let publish = |p: &coverage_core::layer1::Layer1Plan, why: &str| -> Result<Vec<RegionAssignment>, NodeError> {
        let members: Vec<u32> = (0..p.robots())
            .filter(|&i| p.region_of_robot[i] != coverage_core::adaptive::UNASSIGNED)
            .map(|i| i as u32 + 1)
            .collect();
        log::warn!("{why}: plan version {} with ℓ = {} for robots {members:?}", p.version, p.l());
        let msgs = crate::assignment::assignment_messages(p, clock.now());
        for m in &msgs {
            log::info!("  region {}/{}: robots {:?}", m.region_index, m.region_count, m.robot_ids);
            publisher.publish(m.clone()).map_err(|e| NodeError::Run(format!("publishing the assignment: {e:?}")))?;
        }
        Ok(msgs)
    };
    let mut inbox = crate::inbox::Inbox::default();
    {
        let mut v: Vec<futures::stream::BoxStream<'_, _>> = Vec::new();
        for s in &subs {
            v.push(s.async_stream().map(Ev::Status).boxed());
        }
        v.push(poses_sub.async_stream().map(Ev::Poses).boxed());
        v.push(map_sub.async_stream().map(Ev::Map).boxed());
        let mut events = select_all(v);
        let mut tick = tokio::time::interval(std::time::Duration::from_millis(100));
        loop {
            tokio::select! {
                _ = &mut *shutdown => break,
                Some(e) = events.next() => match e {
                    Ev::Status(r) => if let Some((s, _)) = inbox.accept("/robot_N/controller_status", r) {
                        if let Err((k, why)) = core.on_status(&s, std::time::Instant::now()) {
                            inbox.drop("/robot_N/controller_status", k, &why);
                        }
                    },
                    Ev::Poses(r) => if let Some((p, _)) = inbox.accept(topics::POSES, r) {
                        if let Err((k, why)) = core.on_poses(&p) {
                            inbox.drop(topics::POSES, k, &why);
                        }
                    },
                    Ev::Map(r) => if let Some((m, _)) = inbox.decoded(topics::TARGETS, r) {
                        match core.on_map(&m, std::time::Instant::now()) {
                            Ok(Some(p)) => msgs = publish(&p, &format!("new targets map ({} grids)", core.targets().len()))?,
                            Ok(None) if core.map_pending() => log::debug!(
                                "{}: a map sooner than min_interval_s after the last one taken; held",
                                topics::TARGETS
                            ),
                            Ok(None) => log::debug!("{}: the current targets again; nothing changes", topics::TARGETS),
                            Err((k, why)) => inbox.drop(topics::TARGETS, k, &format!("{why}; the targets are unchanged")),
                        }
                    },
                },
                _ = tick.tick() => {
                    let held_map = core.map_pending();
                    if let Some(p) = core.on_tick(std::time::Instant::now()) {
                        let why = if held_map && !core.map_pending() {
                            format!("new targets map ({} grids, held for min_interval_s)", core.targets().len())
                        } else {
                            "re-allocation".to_string()
                        };
                        msgs = publish(&p, &why)?;
                    }
                },
            }
        }
    }
    drop(map_sub);
    drop(poses_sub);
    drop(subs);
    let maps_dropped = inbox.dropped_of(topics::TARGETS, crate::inbox::DropKind::Invalid)
        + inbox.dropped_of(topics::TARGETS, crate::inbox::DropKind::Undecodable);
    Ok(AllocatorOutcome { assignments: msgs, counters: core.counters.clone(), maps_dropped })
}
