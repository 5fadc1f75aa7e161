//! In-process harness: every node of the system as a tokio task over DDS on its own domain.
#![allow(dead_code)]

use coverage_core::config::Config;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use coverage_nodes::allocator::{run_task_allocator, AllocatorOptions};
use coverage_nodes::controller::{run_coverage_controller, ControllerOptions, ControllerOutcome};
use coverage_nodes::density_server::{run_density_server, DensityOptions, DensityOutcome};
use coverage_nodes::plan::{Plan, Selection};
use coverage_nodes::qos;
use coverage_nodes::ros::{context, RosNode};
use coverage_nodes::sim::{run_swarm_sim, SimOptions, SimOutcome};
use coverage_nodes::topics::ASSIGNMENTS as ASSIGNMENTS_TOPIC;
use futures::StreamExt;
use ros2_client::Context;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::watch;
use tokio::task::JoinHandle;

pub const SCENARIO: &str = "clustered-heterogeneous";

/// config/paper.yaml with a shorter run, recording every step.
pub fn config(duration_s: f64) -> Config {
    coverage_nodes::cli::init_logging();
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/paper.yaml");
    let mut c = Config::load(&path).expect("paper config");
    c.simulation.duration_s = duration_s;
    c.simulation.record_interval_s = c.simulation.dt_s;
    c
}

pub fn plan(config: Config, l: usize, start: usize) -> Arc<Plan> {
    Arc::new(Selection::new(config, SCENARIO, Some(l), start).unwrap().prepare().unwrap())
}

pub struct Stop {
    tx: watch::Sender<bool>,
}

impl Stop {
    pub fn new() -> Stop {
        Stop { tx: watch::channel(false).0 }
    }
    pub fn signal(&self) -> impl std::future::Future<Output = ()> + Send + 'static {
        let mut rx = self.tx.subscribe();
        async move {
            let _ = rx.wait_for(|v| *v).await;
        }
    }
    pub fn fire(&self) {
        let _ = self.tx.send(true);
    }
}

pub fn spawn_allocator(ctx: &Context, plan: &Arc<Plan>, stop: &Stop) -> JoinHandle<()> {
    let (ctx, plan, sig) = (ctx.clone(), plan.clone(), stop.signal());
    tokio::spawn(async move {
        run_task_allocator(&ctx, &plan, AllocatorOptions::default(), sig).await.expect("allocator");
    })
}

/// A density server of region J: it needs nothing but its assignment.
pub fn spawn_density(ctx: &Context, region: usize, stop: &Stop) -> JoinHandle<DensityOutcome> {
    let (ctx, sig) = (ctx.clone(), stop.signal());
    tokio::spawn(async move {
        run_density_server(&ctx, DensityOptions { region, ..DensityOptions::default() }, sig).await.expect("density")
    })
}

/// Robot N's controller: it needs nothing but its assignment.
pub fn spawn_controller(
    ctx: &Context,
    robot: usize,
    stale_after: Duration,
    stop: &Stop,
) -> JoinHandle<ControllerOutcome> {
    spawn_controller_with(ctx, ControllerOptions::new(robot, stale_after), stop)
}

pub fn spawn_controller_with(ctx: &Context, opts: ControllerOptions, stop: &Stop) -> JoinHandle<ControllerOutcome> {
    let (ctx, sig) = (ctx.clone(), stop.signal());
    tokio::spawn(async move { run_coverage_controller(&ctx, opts, sig).await.expect("controller") })
}

/// The sim options with the run length of the plan's config.
pub fn sim_options(plan: &Plan, opts: SimOptions) -> SimOptions {
    SimOptions { duration_s: plan.selection.config.simulation.duration_s, ..opts }
}

/// Runs swarm_sim for the plan's duration.
pub async fn run_sim(
    ctx: &Context,
    plan: &Plan,
    opts: SimOptions,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<SimOutcome, coverage_nodes::NodeError> {
    run_swarm_sim(ctx, sim_options(plan, opts), shutdown).await
}

/// Waits (bounded) until a fresh latched subscriber has all ℓ assignments.
pub async fn wait_for_assignments(ctx: &Context, l: usize) -> Vec<RegionAssignment> {
    let mut node = RosNode::new(ctx, "/", "test_assignment_probe").unwrap();
    let sub = node.subscription::<RegionAssignment>(ASSIGNMENTS_TOPIC, &qos::latched(l)).unwrap();
    let mut got: Vec<RegionAssignment> = Vec::new();
    {
        let mut st = Box::pin(sub.async_stream());
        while got.len() < l {
            let (a, _) = tokio::time::timeout(Duration::from_secs(20), st.next())
                .await
                .expect("assignments within 20 s")
                .unwrap()
                .unwrap();
            if !got.iter().any(|g| g.region_index == a.region_index) {
                got.push(a);
            }
        }
    }
    drop(sub);
    node.shutdown().await;
    got.sort_by_key(|a| a.region_index);
    got
}

pub struct SystemRun {
    pub sim: SimOutcome,
    pub controllers: Vec<ControllerOutcome>,
    pub densities: Vec<DensityOutcome>,
}

/// Starts allocator, density servers and controllers, runs the sim to completion, stops the rest.
/// `before_sim` runs after the other nodes were spawned and before the sim starts.
pub async fn run_system<F, Fut>(
    domain: u16,
    plan: Arc<Plan>,
    sim: SimOptions,
    stale_after: Duration,
    before_sim: F,
) -> SystemRun
where
    F: FnOnce(Context) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    run_system_with(domain, plan, sim, |i| ControllerOptions::new(i, stale_after), before_sim).await
}

/// [`run_system`] with robot i's controller options from `controller(i)` (1-based).
pub async fn run_system_with<F, Fut>(
    domain: u16,
    plan: Arc<Plan>,
    sim: SimOptions,
    controller: impl Fn(usize) -> ControllerOptions,
    before_sim: F,
) -> SystemRun
where
    F: FnOnce(Context) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let ctx = context(domain).unwrap();
    let stop = Stop::new();
    let (n, l) = (plan.selection.robots, plan.l());
    let alloc = spawn_allocator(&ctx, &plan, &stop);
    let dens: Vec<_> = (1..=l).map(|j| spawn_density(&ctx, j, &stop)).collect();
    let ctls: Vec<_> = (1..=n).map(|i| spawn_controller_with(&ctx, controller(i), &stop)).collect();
    before_sim(ctx.clone()).await;
    let sim_stop = Stop::new();
    let out = run_sim(&ctx, &plan, sim, sim_stop.signal()).await.expect("sim");
    stop.fire();
    alloc.await.unwrap();
    let densities = futures::future::join_all(dens).await.into_iter().map(Result::unwrap).collect();
    let controllers = futures::future::join_all(ctls).await.into_iter().map(Result::unwrap).collect();
    drop(ctx);
    SystemRun { sim: out, controllers, densities }
}

/// Reads assignments until a complete set of a version above `after` arrives; returns it.
pub async fn next_version<I, E: std::fmt::Debug>(
    st: &mut (impl futures::Stream<Item = Result<(RegionAssignment, I), E>> + Unpin),
    after: u32,
    deadline: Duration,
) -> Vec<RegionAssignment> {
    let mut by_version: BTreeMap<u32, BTreeMap<u32, RegionAssignment>> = BTreeMap::new();
    let t0 = Instant::now();
    loop {
        let left = deadline
            .checked_sub(t0.elapsed())
            .unwrap_or_else(|| panic!("no version above {after} within {deadline:?}"));
        let (a, _) = tokio::time::timeout(left, st.next())
            .await
            .unwrap_or_else(|_| panic!("no version above {after} within {deadline:?}"))
            .unwrap()
            .unwrap();
        if a.plan_version <= after {
            continue;
        }
        let set = by_version.entry(a.plan_version).or_default();
        set.insert(a.region_index, a.clone());
        if set.len() == a.region_count as usize {
            return set.values().cloned().collect();
        }
    }
}

/// Re-allocation on, with timings short enough for a test run (lost after 1.5 s, back after 2 s,
/// at most one change per 0.5 s); returns the section.
pub fn fast_reallocation(cfg: &mut Config) -> &coverage_core::adaptive::ReallocationConfig {
    let r = &mut cfg.adaptive.reallocation;
    r.enabled = true;
    r.lost_after_s = 1.5;
    r.rejoin_after_s = 2.0;
    r.min_interval_s = 0.5;
    r
}
