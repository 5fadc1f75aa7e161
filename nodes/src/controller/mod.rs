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

pub use self::core::{Accepted, ControllerCore, ControllerOutcome, ControllerOutput, GainOverrides, HardwareFacts};

use crate::cli::RosArgs;
use crate::error::NodeError;
use crate::inbox::{DropKind, Inbox};
use crate::params::{as_f64, as_i64, learn_plan, plan_specs, ParamSpec, ParamTable, Rule};
use crate::ros::{fuse_shutdown, publish, RosNode};
use crate::topics;
use coverage_core::coverage::ControllerParams;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment};
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
use coverage_msgs::sensor_msgs::BatteryState;
use futures::StreamExt;
use ros2_client::{Context, ParameterValue};
use std::future::Future;
use std::time::{Duration, Instant};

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
    /// Batteries (`adaptive.battery` of a config): read `/robot_N/battery_state` and fly home
    /// by the return rule (needs positions from `/swarm/poses` or `/robot_N/pose`: a robot
    /// flying home gets no patches). None: off.
    pub battery: Option<coverage_core::battery::BatteryConfig>,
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
            battery: None,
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
            "actuator box |u_x|, |u_y| (swarm_sim clamps to the same value; checked against the assignment)",
        ),
    ];
    specs.extend(plan_specs());
    let mut t = ParamTable::new(specs, opts.ros.use_sim_time);
    t.apply_overrides(&opts.ros.params)?;
    Ok(t)
}

/// A double parameter's value if set (not the NaN placeholder).
fn given(table: &ParamTable, name: &str) -> Option<f64> {
    table.value(name).and_then(as_f64).filter(|v| !v.is_nan())
}

/// How often the staleness check runs for a deadline.
fn stale_check_period(stale_after: Duration) -> tokio::time::Interval {
    let mut t = tokio::time::interval((stale_after / 5).clamp(Duration::from_millis(5), Duration::from_millis(100)));
    t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    t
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
    let id = opts.robot as u32;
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
    if opts.battery.is_some() && opts.pose_source == PoseSource::Patch {
        return Err(NodeError::Usage(
            "batteries need --pose-source swarm or topic: a robot flying home to charge gets no patches".into(),
        ));
    }
    let mut core = ControllerCore::new(id, opts.pose_source, opts.sync, opts.status_every, stale_after, facts, gains);
    if let Some(b) = &opts.battery {
        core.enable_battery(b.clone());
    }
    let mut shutdown = fuse_shutdown(shutdown);
    let (ns, name) = opts.ros.node_name(&format!("/robot_{}", opts.robot), "coverage_controller");
    let (mut node, mut param_rx) = RosNode::with_params(ctx, &ns, &name, &table)?;
    let assign_sub =
        node.subscription::<RegionAssignment>(topics::ASSIGNMENTS, &topics::qos_of(topics::ASSIGNMENTS, 64))?;
    let pose_name = topics::pose(opts.robot);
    let pose_sub = match opts.pose_source {
        PoseSource::Topic => Some(node.subscription::<PoseStamped>(&pose_name, &topics::qos_of(&pose_name, 1))?),
        PoseSource::Swarm | PoseSource::Patch => None,
    };
    let poses_sub = match opts.pose_source {
        PoseSource::Swarm | PoseSource::Topic => {
            Some(node.subscription::<PoseArray>(topics::POSES, &topics::qos_of(topics::POSES, 1))?)
        }
        PoseSource::Patch => None,
    };
    let patch_name = topics::density_patch(opts.robot);
    let patch_sub = node.subscription::<DensityPatch>(&patch_name, &topics::qos_of(&patch_name, 1))?;
    let cmd_name = topics::cmd_vel(opts.robot);
    let cmd_pub = node.publisher::<TwistStamped>(&cmd_name, &topics::qos_of(&cmd_name, 1))?;
    let status_name = topics::controller_status(opts.robot);
    let status_pub = node.publisher::<ControllerStatus>(&status_name, &topics::qos_of(&status_name, 1))?;
    let mut assign_stream = Box::pin(assign_sub.async_stream());
    let mut pose_stream = match &pose_sub {
        Some(s) => s.async_stream().boxed(),
        None => futures::stream::pending().boxed(),
    };
    let mut poses_stream = match &poses_sub {
        Some(s) => s.async_stream().boxed(),
        None => futures::stream::pending().boxed(),
    };
    let mut patch_stream = Box::pin(patch_sub.async_stream());
    let battery_name = topics::battery_state(opts.robot);
    let battery_sub = match &opts.battery {
        Some(_) => Some(node.subscription::<BatteryState>(&battery_name, &topics::qos_of(&battery_name, 1))?),
        None => None,
    };
    let mut battery_stream = match &battery_sub {
        Some(s) => s.async_stream().boxed(),
        None => futures::stream::pending().boxed(),
    };
    let mut stale_timer = stale_check_period(stale_after);
    let mut waiting = tokio::time::interval(Duration::from_secs(5));
    waiting.tick().await;
    let mut inbox = Inbox::default();
    let mut failure: Option<String> = None;

    loop {
        let outputs: Result<Vec<ControllerOutput>, (&str, DropKind, String)> = tokio::select! {
            _ = &mut shutdown => break,
            Some(u) = param_rx.recv() => {
                match (u.name.as_str(), as_f64(&u.value), as_i64(&u.value)) {
                    ("approach_gain_per_s", Some(x), _) => core.set_gains(GainOverrides { approach_gain_per_s: Some(x), barrier_gain: None }),
                    ("barrier_gain", Some(x), _) => core.set_gains(GainOverrides { approach_gain_per_s: None, barrier_gain: Some(x) }),
                    ("stale_after_ms", _, Some(ms)) => {
                        core.stale_after = Duration::from_millis(ms.max(1) as u64);
                        stale_timer = stale_check_period(core.stale_after);
                    }
                    _ => {}
                }
                Ok(Vec::new())
            }
            Some(r) = assign_stream.next() => {
                let Some((a, _)) = inbox.accept(topics::ASSIGNMENTS, r) else { continue };
                match core.on_assignment(&a) {
                    Err(e) => { failure = Some(e); break }
                    Ok(None) => Ok(Vec::new()),
                    Ok(Some(acc)) => {
                        learn_plan(&table, &node.node, &a);
                        table.learn(&node.node, "radius_m", ParameterValue::Double(acc.radius_m));
                        table.learn(&node.node, "collision_distance_m", ParameterValue::Double(acc.params.cbf.collision_distance_m));
                        table.learn(&node.node, "max_speed_mps", ParameterValue::Double(acc.params.cbf.max_speed_mps));
                        if let Some(p) = core.params() {
                            table.learn(&node.node, "approach_gain_per_s", ParameterValue::Double(p.approach_gain));
                            table.learn(&node.node, "barrier_gain", ParameterValue::Double(p.cbf.barrier_gain));
                        }
                        Ok(core.after_assignment(Instant::now()))
                    }
                }
            }
            Some(r) = pose_stream.next() => match inbox.accept(&pose_name, r) {
                Some((p, _)) => core.on_pose(&p, Instant::now()).map_err(|(k, w)| (pose_name.as_str(), k, w)),
                None => Ok(Vec::new()),
            },
            Some(r) = poses_stream.next() => match inbox.accept(topics::POSES, r) {
                Some((p, _)) => core.on_poses(&p, Instant::now()).map_err(|(k, w)| (topics::POSES, k, w)),
                None => Ok(Vec::new()),
            },
            Some(r) = patch_stream.next() => match inbox.accept(&patch_name, r) {
                Some((m, _)) => core.on_patch(&m, Instant::now()).map_err(|(k, w)| (patch_name.as_str(), k, w)),
                None => Ok(Vec::new()),
            },
            Some(r) = battery_stream.next() => match inbox.accept(&battery_name, r) {
                Some((m, _)) => core.on_battery(&m).map(|()| Vec::new()).map_err(|(k, w)| (battery_name.as_str(), k, w)),
                None => Ok(Vec::new()),
            },
            _ = stale_timer.tick() => Ok(core.on_tick(Instant::now())),
            _ = waiting.tick(), if !core.assigned() => {
                log::info!("robot {id}: waiting for its assignment on {} (is task_allocator running on this ROS_DOMAIN_ID?)",
                    topics::ASSIGNMENTS);
                Ok(Vec::new())
            }
        };
        match outputs {
            Err((topic, kind, why)) => inbox.drop(topic, kind, &why),
            Ok(outs) => {
                for o in outs {
                    match o {
                        ControllerOutput::Cmd(c) => publish(&cmd_pub, c, "cmd_vel"),
                        ControllerOutput::Status(s) => publish(&status_pub, s, "controller_status"),
                    }
                }
            }
        }
    }
    let mut out = core.out.clone();
    out.malformed_pose =
        inbox.dropped_of(&pose_name, DropKind::Undecodable) + inbox.dropped_of(&pose_name, DropKind::Invalid);
    out.malformed_patch =
        inbox.dropped_of(&patch_name, DropKind::Undecodable) + inbox.dropped_of(&patch_name, DropKind::Invalid);
    out.malformed_other = [topics::POSES, topics::ASSIGNMENTS]
        .iter()
        .map(|t| inbox.dropped_of(t, DropKind::Undecodable) + inbox.dropped_of(t, DropKind::Invalid))
        .sum();
    drop((assign_stream, pose_stream, poses_stream, patch_stream, battery_stream));
    drop((assign_sub, pose_sub, poses_sub, patch_sub, battery_sub));
    drop(cmd_pub);
    drop(status_pub);
    node.shutdown().await;
    match failure {
        Some(e) => Err(NodeError::Run(e)),
        None => Ok(out),
    }
}
