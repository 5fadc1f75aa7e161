//! `swarm_sim`: the robots' kinematics ṗ = u, the simulation clock and the run record.
//!
//! It learns the plan (team, bases, regions, step, actuator box) from the allocator's
//! assignments, then runs. Lockstep (default): at step k it publishes `/swarm/poses`, `/clock`
//! and every `/robot_N/pose` (stamp k·dt), then waits for every robot's `/robot_N/cmd_vel`
//! stamped k·dt and, at the record-interval steps, every region's `/region_J/status` of step k
//! (the logic is [`SimCore`]: the same kinematics as the headless `World`, hence the same
//! trajectory as `run_one`). Step 0 is re-sent every `resend` until everyone has answered it
//! once (start-up: late subscribers miss volatile samples), within `startup_timeout`; after the
//! last step its poses are re-sent once more so every controller reports its final solver counts.
//!
//! `/clock` goes out with every step's poses, or every `clock_every` steps. In real-time mode it
//! goes out half a period after the step's poses instead: every ros2-client node's spinner
//! subscribes `/clock`, so a sample sent with the poses would wake every process of the graph just
//! when the density servers and controllers are working on the step.
//!
//! Real-time: steps on a wall timer of `1/rate_hz` (tokio interval with
//! `MissedTickBehavior::Skip`: a late tick is not bursted to catch up; the missed ticks are
//! counted and sim time falls behind wall time) using the latest command per robot.

pub mod core;
pub mod gate;

pub use self::core::{SimCore, SimOutcome, Suspect, Wait};

use self::gate::{CmdGate, Gated, NodeWriters, ParticipantInfo};
use crate::assignment::plan_from;
use crate::cli::RosArgs;
use crate::conv::{pose_array, pose_stamped, StepClock};
use crate::diagnostics::{Diagnostics, RobotHealth, SwarmHealth};
use crate::error::NodeError;
use crate::inbox::{DropKind, Inbox};
use crate::params::{as_bool, as_f64, as_i64, learn_plan, plan_specs, ParamSpec, ParamTable, Rule};
use crate::ros::{fuse_shutdown, publish, RosNode};
use crate::topics;
use coverage_core::geom::Vec2;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, RegionAssignment, RegionStatus};
use coverage_msgs::diagnostic_msgs::DiagnosticArray;
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
use coverage_msgs::rosgraph_msgs::Clock;
use coverage_msgs::sensor_msgs::BatteryState;
use futures::stream::{select_all, StreamExt};
use ros2_client::{Context, Gid, ParameterValue, Publisher};
use std::collections::BTreeMap;
use std::future::Future;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Lockstep,
    Realtime,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
}

#[derive(Clone, Debug)]
pub struct SimOptions {
    pub mode: Mode,
    /// Run length, sim seconds.
    pub duration_s: f64,
    /// Write the RunRecord JSON here (one line).
    pub record: Option<PathBuf>,
    /// Record every step instead of every `record_interval_s`.
    pub record_every_step: bool,
    /// Keep the raw (unrounded) positions of every step in the outcome.
    pub keep_trajectory: bool,
    pub cmd_timeout: Duration,
    /// Lockstep: a step still incomplete after this long fails the run, naming the nodes that did
    /// not answer (a missing answer is re-requested every `resend`, never substituted).
    pub lockstep_timeout: Duration,
    pub startup_timeout: Duration,
    pub resend: Duration,
    /// Real-time mode step rate.
    pub rate_hz: f64,
    /// Publish `/clock` every this many steps (1: every step). Every ros2-client node's spinner
    /// subscribes `/clock`, so each sample is one delivery per node of the graph.
    pub clock_every: u64,
    /// Progress line on stderr about once a second.
    pub progress: bool,
    /// `/diagnostics` publish rate (wall clock); 0 = off.
    pub diagnostics_rate_hz: f64,
    /// The (scenario, ℓ, start) the operator asked for: a plan from the assignments that differs
    /// is refused (a stale allocator of another run on the same domain).
    pub expect: Option<(String, usize, usize)>,
    /// Take `/robot_N/cmd_vel` only from the writer of node `/robot_N/coverage_controller`.
    pub cmd_from_controller_only: bool,
    /// Batteries (`adaptive.battery` of the config): integrated per robot and published on
    /// `/robot_N/battery_state` once a simulated second. None: off.
    pub battery: Option<coverage_core::battery::BatteryModel>,
    pub ros: RosArgs,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            mode: Mode::Lockstep,
            duration_s: 120.0,
            record: None,
            record_every_step: false,
            keep_trajectory: false,
            cmd_timeout: Duration::from_millis(2000),
            lockstep_timeout: Duration::from_secs(10),
            startup_timeout: Duration::from_secs(60),
            resend: Duration::from_millis(250),
            rate_hz: 50.0,
            clock_every: 1,
            progress: false,
            diagnostics_rate_hz: 2.0,
            expect: None,
            cmd_from_controller_only: true,
            battery: None,
            ros: RosArgs::default(),
        }
    }
}

/// A received sample, before the inbox's checks.
type Raw<M> = Result<(M, ()), String>;

fn raw<M>(r: Result<(M, ros2_client::MessageInfo), ros2_client::ReadError>) -> Raw<M> {
    r.map(|x| (x.0, ())).map_err(|e| format!("{e:?}"))
}

/// A received sample with its writer.
fn with_writer<M>(r: Result<(M, ros2_client::MessageInfo), ros2_client::ReadError>) -> Result<(M, Gid), String> {
    r.map(|(m, info)| (m, info.publisher_gid())).map_err(|e| format!("{e:?}"))
}

enum Event {
    Cmd(usize, Result<(TwistStamped, Gid), String>),
    Status(usize, Raw<RegionStatus>),
    CtlStatus(usize, Raw<ControllerStatus>),
    Discovery(Raw<ParticipantInfo>),
}

struct Pubs {
    clock: Publisher<Clock>,
    /// `/clock` at steps that are multiples of this.
    clock_every: u64,
    poses: Vec<Publisher<PoseStamped>>,
    all: Publisher<PoseArray>,
}

impl Pubs {
    /// `/swarm/poses` first: it is what the density servers (the next hop of the step) wait for;
    /// `/clock` too if `with_clock` (else the caller sends it later with [`Pubs::clock`]).
    fn step(&self, clock: &StepClock, k: u64, pos: &[Vec2], with_clock: bool) {
        let stamp = clock.stamp(k);
        publish(&self.all, pose_array(pos, stamp), topics::POSES);
        if with_clock {
            self.clock(clock, k);
        }
        for (p, x) in self.poses.iter().zip(pos) {
            publish(p, pose_stamped(*x, stamp), "pose");
        }
    }

    /// `/clock` at step k, if k is one of the `clock_every` steps.
    fn clock(&self, clock: &StepClock, k: u64) {
        if k.is_multiple_of(self.clock_every) {
            publish(&self.clock, Clock { clock: clock.stamp(k) }, topics::CLOCK);
        }
    }
}

/// swarm_sim's ROS parameters: live rate, deadline and progress; the rest read-only (the plan's
/// facts learned from the assignments).
pub fn sim_param_table(opts: &SimOptions) -> Result<ParamTable, NodeError> {
    let record = opts.record.as_ref().map_or(String::new(), |p| p.display().to_string());
    let mut specs = vec![
        ParamSpec::live(
            "rate_hz",
            ParameterValue::Double(opts.rate_hz),
            Rule::rate_hz(1000.0),
            "real-time mode: wall-clock step rate, Hz",
        ),
        ParamSpec::live(
            "cmd_timeout_ms",
            ParameterValue::Integer(opts.cmd_timeout.as_millis().min(i64::MAX as u128) as i64),
            Rule::Integer { min: 1, max: 600_000 },
            "a robot whose cmd_vel has not arrived for this long: zero in real time; warned and re-requested in lockstep, ms",
        ),
        ParamSpec::live("progress", ParameterValue::Boolean(opts.progress), Rule::Any, "progress line on stderr"),
        ParamSpec::live(
            "diagnostics_rate_hz",
            ParameterValue::Double(opts.diagnostics_rate_hz),
            Rule::rate_hz_or_off(100.0),
            "/diagnostics publish rate (wall clock), Hz; 0 = off",
        ),
        ParamSpec::fixed("mode", ParameterValue::String(opts.mode.as_str().into()), "lockstep or realtime"),
        ParamSpec::fixed("duration_s", ParameterValue::Double(opts.duration_s), "sim seconds to run"),
        ParamSpec::fixed(
            "max_speed_mps",
            ParameterValue::Double(f64::NAN),
            "actuator box |u_x|, |u_y|: commands are clamped to it (from the assignments)",
        ),
        ParamSpec::fixed("robots", ParameterValue::Integer(-1), "team size n (from the assignments)"),
        ParamSpec::fixed("record", ParameterValue::String(record), "run record file ('' = none)"),
        ParamSpec::fixed(
            "cmd_from_controller_only",
            ParameterValue::Boolean(opts.cmd_from_controller_only),
            "take /robot_N/cmd_vel only from the writer of node /robot_N/coverage_controller \
             (false: from any writer, e.g. a test driver or teleop)",
        ),
    ];
    specs.extend(plan_specs());
    let mut t = ParamTable::new(specs, opts.ros.use_sim_time);
    t.apply_overrides(&opts.ros.params)?;
    Ok(t)
}

/// Applies a live parameter; false for a name that is not live here.
fn apply_param(opts: &mut SimOptions, name: &str, v: &ParameterValue) -> bool {
    match name {
        "rate_hz" => opts.rate_hz = as_f64(v).unwrap_or(opts.rate_hz),
        "cmd_timeout_ms" => {
            opts.cmd_timeout = as_i64(v).map_or(opts.cmd_timeout, |ms| Duration::from_millis(ms.max(1) as u64))
        }
        "progress" => opts.progress = as_bool(v).unwrap_or(opts.progress),
        "diagnostics_rate_hz" => opts.diagnostics_rate_hz = as_f64(v).unwrap_or(opts.diagnostics_rate_hz),
        _ => return false,
    }
    true
}

/// The `/diagnostics` timer (a rate of 0 keeps a slow timer whose ticks are ignored).
fn diagnostics_timer(rate_hz: f64) -> tokio::time::Interval {
    let mut t = tokio::time::interval(crate::conv::period_from_hz(if rate_hz > 0.0 { rate_hz } else { 1.0 }));
    t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    t
}

/// The real-time ticker for `rate_hz`, first tick one period from now.
fn step_ticker(rate_hz: f64) -> (Duration, tokio::time::Interval) {
    let period = crate::conv::period_from_hz(rate_hz.max(1e-3));
    let mut t = tokio::time::interval_at(tokio::time::Instant::now() + period, period);
    t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    (period, t)
}

/// Collects assignment samples until one plan version is complete; None at shutdown or timeout.
async fn wait_for_plan(
    node: &mut RosNode,
    inbox: &mut Inbox,
    startup_timeout: Duration,
    shutdown: &mut std::pin::Pin<Box<futures::future::Fuse<impl Future<Output = ()>>>>,
) -> Result<Option<(coverage_core::layer1::Layer1Plan, RegionAssignment)>, NodeError> {
    let sub = node.subscription::<RegionAssignment>(topics::ASSIGNMENTS, &topics::qos_of(topics::ASSIGNMENTS, 64))?;
    let mut stream = Box::pin(sub.async_stream());
    let deadline = tokio::time::Instant::now() + startup_timeout;
    let mut waiting = tokio::time::interval(Duration::from_secs(5));
    waiting.tick().await;
    let mut by_version: BTreeMap<u32, BTreeMap<u32, RegionAssignment>> = BTreeMap::new();
    let plan = loop {
        tokio::select! {
            _ = &mut *shutdown => break None,
            _ = tokio::time::sleep_until(deadline) => {
                return Err(NodeError::Run(format!(
                    "start-up: no complete set of region assignments on {} within {startup_timeout:?} \
                     (is task_allocator running on this ROS_DOMAIN_ID?)", topics::ASSIGNMENTS)));
            }
            _ = waiting.tick() => log::info!("waiting for the region assignments on {}", topics::ASSIGNMENTS),
            Some(r) = stream.next() => {
                let Some((a, _)) = inbox.accept(topics::ASSIGNMENTS, r) else { continue };
                let set = by_version.entry(a.plan_version).or_default();
                set.insert(a.region_index, a.clone());
                if set.len() == a.region_count as usize {
                    let msgs: Vec<RegionAssignment> = set.values().cloned().collect();
                    match plan_from(&msgs) {
                        Ok(p) => break Some((p, a)),
                        Err(e) => {
                            inbox.drop(topics::ASSIGNMENTS, crate::inbox::DropKind::Invalid, &e);
                            by_version.remove(&a.plan_version);
                        }
                    }
                }
            }
        }
    };
    drop(stream);
    drop(sub);
    Ok(plan)
}

/// Runs the simulation until the duration is reached (or `shutdown`).
pub async fn run_swarm_sim(
    ctx: &Context,
    mut opts: SimOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<SimOutcome, NodeError> {
    let t0 = Instant::now();
    if opts.ros.use_sim_time {
        log::warn!("use_sim_time is ignored by swarm_sim: it is the /clock source");
    }
    let mut shutdown = fuse_shutdown(shutdown);
    let table = sim_param_table(&opts)?;
    for s in table.specs() {
        apply_param(&mut opts, s.name, &s.value);
    }
    let (ns, name) = opts.ros.node_name("/", "swarm_sim");
    let (mut node, mut param_rx) = RosNode::with_params(ctx, &ns, &name, &table)?;
    let mut inbox = Inbox::default();
    let Some((plan, first)) = wait_for_plan(&mut node, &mut inbox, opts.startup_timeout, &mut shutdown).await? else {
        node.shutdown().await;
        return Err(NodeError::Run("stopped before the assignments arrived".into()));
    };
    if let Some((scenario, l, start)) = &opts.expect {
        if plan.scenario != *scenario || plan.l() != *l || plan.start != *start {
            node.shutdown().await;
            return Err(NodeError::Usage(format!(
                "the assignments on {} are for scenario '{}', ℓ = {}, start {}, not the '{scenario}', ℓ = {l}, start {start}                  this run was started with (another allocator on this ROS_DOMAIN_ID?)",
                topics::ASSIGNMENTS, plan.scenario, plan.l(), plan.start
            )));
        }
    }
    learn_plan(&table, &node.node, &first);
    table.learn(&node.node, "max_speed_mps", ParameterValue::Double(plan.control.cbf.max_speed_mps));
    table.learn(&node.node, "robots", ParameterValue::Integer(plan.robots() as i64));
    let mut core =
        SimCore::new(opts.mode, plan, opts.duration_s, opts.record_every_step, opts.keep_trajectory, Instant::now())
            .map_err(NodeError::Usage)?;
    if let Some(m) = &opts.battery {
        let m = coverage_core::battery::BatteryModel {
            flight: coverage_core::battery::HomeFlight { dt_s: core.plan.dt_s, ..m.flight },
            ..m.clone()
        };
        core.enable_batteries(m);
    }
    let (n, l) = (core.n(), core.l());
    let clock = core.clock;
    let dt = core.plan.dt_s;
    let steps = core.steps;
    let q = topics::qos_of(topics::POSES, l);
    let pubs = Pubs {
        clock: node.publisher::<Clock>(topics::CLOCK, &q)?,
        clock_every: opts.clock_every.max(1),
        poses: (1..=n).map(|i| node.publisher::<PoseStamped>(&topics::pose(i), &q)).collect::<Result<_, _>>()?,
        all: node.publisher::<PoseArray>(topics::POSES, &q)?,
    };
    let diag_pub = node.publisher::<DiagnosticArray>(topics::DIAGNOSTICS, &q)?;
    let battery_pubs = match &core.battery {
        Some(_) => (1..=n)
            .map(|i| {
                let t = topics::battery_state(i);
                node.publisher::<BatteryState>(&t, &topics::qos_of(&t, l))
            })
            .collect::<Result<Vec<_>, _>>()?,
        None => Vec::new(),
    };
    // Once a simulated second.
    let battery_every = ((1.0 / core.plan.dt_s).round() as u64).max(1);
    let publish_batteries = |core: &SimCore, k: u64| {
        if let Some(b) = core.battery.as_ref().filter(|_| k.is_multiple_of(battery_every)) {
            for (i, p) in battery_pubs.iter().enumerate() {
                let m = crate::conv::battery_state(&b.model, b.energy_j[i], b.landed[i], i + 1, clock.stamp(k));
                publish(p, m, "battery_state");
            }
        }
    };
    let mut diag = Diagnostics::default();
    let mut diag_timer = diagnostics_timer(opts.diagnostics_rate_hz);
    let cmd_names: Vec<String> = (1..=n).map(topics::cmd_vel).collect();
    let status_names: Vec<String> = (1..=l).map(topics::region_status).collect();
    let ctl_names: Vec<String> = (1..=n).map(topics::controller_status).collect();
    let cmd_subs = cmd_names.iter().map(|t| node.subscription::<TwistStamped>(t, &q)).collect::<Result<Vec<_>, _>>()?;
    let status_subs =
        status_names.iter().map(|t| node.subscription::<RegionStatus>(t, &q)).collect::<Result<Vec<_>, _>>()?;
    let ctl_subs =
        ctl_names.iter().map(|t| node.subscription::<ControllerStatus>(t, &q)).collect::<Result<Vec<_>, _>>()?;
    let discovery = node.discovery_info_subscription(ctx)?;
    let enforce = table.value("cmd_from_controller_only").and_then(as_bool).unwrap_or(true);
    if !enforce {
        log::warn!("cmd_from_controller_only is false: any writer on this domain can command the robots");
    }
    let mut writers = NodeWriters::default();
    let mut gate = CmdGate::new((1..=n).map(topics::controller_node).collect(), enforce);
    let mut events = {
        let mut v: Vec<futures::stream::BoxStream<'_, Event>> = Vec::new();
        for (i, s) in cmd_subs.iter().enumerate() {
            v.push(s.async_stream().map(move |r| Event::Cmd(i, with_writer(r))).boxed());
        }
        for (j, s) in status_subs.iter().enumerate() {
            v.push(s.async_stream().map(move |r| Event::Status(j, raw(r))).boxed());
        }
        for (i, s) in ctl_subs.iter().enumerate() {
            v.push(s.async_stream().map(move |r| Event::CtlStatus(i, raw(r))).boxed());
        }
        v.push(discovery.async_stream().map(|r| Event::Discovery(raw(r))).boxed());
        select_all(v)
    };
    let mut last_progress = Instant::now();

    pubs.step(&clock, 0, &core.pos, true);
    publish_batteries(&core, 0);
    let mut started = false;
    let mut finishing = false;
    let mut deadline = tokio::time::Instant::now() + opts.startup_timeout;
    let mut resend = tokio::time::interval(opts.resend);
    resend.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let (mut period, mut ticker) = step_ticker(opts.rate_hz);
    let mut last_tick: Option<tokio::time::Instant> = None;
    // Real-time mode: when the `/clock` of step k is due (half a period after its poses).
    let mut clock_due: Option<tokio::time::Instant> = None;
    // Lockstep: why the run gave up.
    let mut failure: Option<String> = None;

    'run: loop {
        // ---- wait for this step's answers (lockstep), or for the next tick (real-time) ----
        let advance: bool = tokio::select! {
            biased;
            _ = &mut shutdown => break 'run,
            Some(u) = param_rx.recv() => {
                if apply_param(&mut opts, &u.name, &u.value) && u.name == "rate_hz" {
                    (period, ticker) = step_ticker(opts.rate_hz);
                    last_tick = None;
                }
                if u.name == "diagnostics_rate_hz" {
                    diag_timer = diagnostics_timer(opts.diagnostics_rate_hz);
                }
                false
            }
            _ = diag_timer.tick() => {
                if opts.diagnostics_rate_hz > 0.0 {
                    let mut h = health(&core, &opts, t0, inbox.dropped());
                    h.foreign_cmds = inbox.dropped_of_kind(DropKind::ForeignWriter);
                    publish(&diag_pub, diag.build(&h, clock.stamp(core.k)), topics::DIAGNOSTICS);
                }
                false
            }
            Some(ev) = events.next() => {
                let now = Instant::now();
                let gated = match ev {
                    Event::Cmd(i, r) => match inbox.decoded(&cmd_names[i], r) {
                        Some((m, w)) => gate.on_cmd(i, w, m, &writers),
                        None => Vec::new(),
                    },
                    Event::Discovery(r) => match inbox.decoded(topics::ROS_DISCOVERY_INFO, r) {
                        Some((info, ())) => match writers.update(&info) {
                            Ok(moved) => {
                                for name in moved {
                                    log::warn!("node {name} is now in another DDS participant (a restart, or a second node of that name): \
                                                commands are taken from its newest participant");
                                }
                                gate.release(&writers)
                            }
                            Err(gate::InfoRefused::TooLarge(why)) => {
                                inbox.drop(topics::ROS_DISCOVERY_INFO, DropKind::Invalid, &why);
                                Vec::new()
                            }
                        },
                        None => Vec::new(),
                    },
                    Event::Status(j, r) => {
                        if let Some((m, ())) = inbox.accept(&status_names[j], r) {
                            core.on_region_status(j, &m);
                        }
                        Vec::new()
                    }
                    Event::CtlStatus(i, r) => {
                        if let Some((m, ())) = inbox.accept(&ctl_names[i], r) {
                            core.on_ctl_status(i, m);
                        }
                        Vec::new()
                    }
                };
                for g in gated {
                    match g {
                        Gated::Pass(i, m) => if let Err((kind, why)) = core.on_cmd(i, &m, now) {
                            inbox.drop(&cmd_names[i], kind, &why);
                        },
                        Gated::Foreign { robot, writer, node } => inbox.drop(&cmd_names[robot], DropKind::ForeignWriter,
                            &format!("from writer {writer} of node {node}, not {}", topics::controller_node(robot + 1))),
                        Gated::Displaced { robot, writer } => inbox.drop(&cmd_names[robot], DropKind::ForeignWriter,
                            &format!("from writer {writer}, which no ROS participant has announced as {}", topics::controller_node(robot + 1))),
                    }
                }
                if finishing {
                    if core.final_statuses_in() { break 'run }
                    false
                } else {
                    opts.mode == Mode::Lockstep && core.complete()
                }
            }
            _ = resend.tick(), if !started || finishing || opts.mode == Mode::Lockstep => {
                if started && !finishing {
                    // Lockstep: re-request the step until every answer is in; never substitute.
                    match core.lockstep_wait(Instant::now(), opts.resend, opts.cmd_timeout, opts.lockstep_timeout) {
                        Wait::Nothing => {}
                        Wait::Resend => pubs.step(&clock, core.k, &core.pos, false),
                        Wait::Fail(suspects) => {
                            failure = Some(core.failure_message(&suspects, core.waited(Instant::now()), |t| {
                                node.node.publisher_count(t) > 0
                            }));
                            break 'run;
                        }
                    }
                } else if opts.mode == Mode::Lockstep || !core.all_commanded() || finishing {
                    pubs.step(&clock, core.k, &core.pos, true);
                }
                false
            }
            _ = tokio::time::sleep_until(deadline), if !started || finishing => {
                if finishing {
                    let missing: Vec<usize> = (0..n).filter(|&i| core.last_ctl[i].as_ref().is_none_or(|c| c.step != steps)).map(|i| i + 1).collect();
                    log::warn!("robots {missing:?}: no controller status of the final step within {:?}: \
                                their solver counts in the record are the latest received", opts.cmd_timeout);
                    break 'run;
                }
                let (robots, regions) = core.missing();
                return Err(NodeError::Run(format!(
                    "start-up: no answer to step 0 within {:?} from robots {robots:?} / regions {regions:?} \
                     (are their controllers and density servers running on this ROS_DOMAIN_ID?)", opts.startup_timeout)));
            }
            _ = tokio::time::sleep_until(clock_due.unwrap_or_else(tokio::time::Instant::now)), if clock_due.is_some() => {
                clock_due = None;
                pubs.clock(&clock, core.k);
                false
            }
            now = ticker.tick(), if opts.mode == Mode::Realtime && started && !finishing => {
                if let Some(prev) = last_tick {
                    let late = now.duration_since(prev).as_secs_f64() / period.as_secs_f64();
                    if late > 1.5 { core.out.missed_ticks += (late.round() as u64).saturating_sub(1); }
                }
                last_tick = Some(now);
                true
            }
        };
        if opts.mode == Mode::Realtime && !started {
            if core.all_commanded() {
                started = true;
                ticker.reset();
                log::info!("every robot answered step 0: real-time stepping at {} Hz", opts.rate_hz);
            }
            if !started {
                continue;
            }
        }
        if !advance {
            continue;
        }
        started = true;

        // ---- step k is complete: record, then integrate ----
        let more = core.record_step();
        if opts.progress && last_progress.elapsed() >= Duration::from_secs(1) {
            last_progress = Instant::now();
            let t = core.k as f64 * dt;
            eprintln!(
                "t = {t:7.2} s  ζ = {:.4}  ({:.1}× real time)",
                coverage_core::world::zeta(&core.zeta_parts).0,
                t / t0.elapsed().as_secs_f64().max(1e-9)
            );
        }
        if !more {
            if opts.mode == Mode::Realtime || core.final_statuses_in() {
                break 'run;
            }
            // Lockstep: re-send the final step so every controller reports its final counts.
            finishing = true;
            pubs.step(&clock, core.k, &core.pos, false);
            deadline = tokio::time::Instant::now() + opts.cmd_timeout;
            continue;
        }
        if clock_due.take().is_some() {
            // The loop ran more than half a period late: the previous step's /clock still goes
            // out, before this step's poses.
            pubs.clock(&clock, core.k);
        }
        let k = core.advance(opts.cmd_timeout, Instant::now());
        pubs.step(&clock, k, &core.pos, opts.mode == Mode::Lockstep);
        publish_batteries(&core, k);
        if opts.mode == Mode::Realtime {
            clock_due = Some(tokio::time::Instant::now() + period / 2);
        }
        deadline = tokio::time::Instant::now() + opts.cmd_timeout;
    }
    let malformed = inbox.dropped();
    let foreign_cmds = inbox.dropped_of_kind(DropKind::ForeignWriter);
    if !gate.holding().is_empty() {
        log::warn!("robots {:?}: a command from a writer no participant announced was never taken", gate.holding());
    }
    drop(events);
    drop((cmd_subs, status_subs, ctl_subs, discovery));
    drop(pubs);
    drop(diag_pub);
    node.shutdown().await;
    if let Some(msg) = failure {
        return Err(NodeError::Run(msg));
    }

    let mut out = core.finish(t0.elapsed());
    out.malformed = malformed;
    out.foreign_cmds = foreign_cmds;
    if let Some(path) = &opts.record {
        let mut s = serde_json::to_string(&out.record).map_err(|e| NodeError::Run(format!("record: {e}")))?;
        s.push('\n');
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| NodeError::Run(format!("creating {}: {e}", dir.display())))?;
        }
        std::fs::write(path, s).map_err(|e| NodeError::Run(format!("writing {}: {e}", path.display())))?;
        log::info!("wrote the run record to {}", path.display());
    }
    Ok(out)
}

/// The diagnostics' view of the run now.
fn health(core: &SimCore, opts: &SimOptions, t0: Instant, malformed: u64) -> SwarmHealth {
    let robots = (0..core.n())
        .map(|i| {
            let r = &core.robots[i];
            let mut h = RobotHealth {
                position: [core.pos[i].x, core.pos[i].y],
                speed_mps: r.speed_mps,
                cmd_age_s: r.last_cmd_rx.map(|t| t.elapsed().as_secs_f64()),
                clamped: r.clamped,
                cmd_timeouts: r.cmd_timeouts,
                ..RobotHealth::default()
            };
            if let Some(c) = &core.last_ctl[i] {
                (h.qp_solves, h.qp_fallbacks, h.stale_events) = (c.qp_solves, c.qp_fallbacks, c.stale_events);
                (h.input_age_s, h.inside_region) = (c.input_age_s, c.inside_region);
            }
            h
        })
        .collect();
    let sim_t = core.k as f64 * core.plan.dt_s;
    let o = &core.out;
    SwarmHealth {
        mode: opts.mode.as_str(),
        step: core.k,
        sim_time_s: sim_t,
        real_time_factor: sim_t / t0.elapsed().as_secs_f64().max(1e-9),
        zeta_parts: core.zeta_parts.clone(),
        cmd_timeouts: o.cmd_timeouts,
        status_timeouts: o.status_timeouts,
        nonfinite_cmds: o.nonfinite_cmds,
        malformed,
        stale_dropped: o.stale_dropped,
        foreign_cmds: 0,
        missed_ticks: o.missed_ticks,
        too_close_steps: o.too_close_steps,
        min_distance_m: core.min_distance(),
        outside_field_steps: o.outside_field_steps,
        cmd_timeout_s: opts.cmd_timeout.as_secs_f64(),
        robots,
    }
}
