//! swarm_sim's run as a state machine ([`Phase`]), a [`NodeCore`] around [`SimCore`]:
//!
//! - **WaitingForPlan**: assignment samples are collected until one plan version is complete
//!   (within the start-up timeout); the plan must be the one asked for.
//! - **Starting**: step 0 is published and re-sent every `resend` until every robot (and, in
//!   lockstep, every region) has answered it once, within the start-up timeout.
//! - **Running**: lockstep steps on each complete set of answers (a missing one is re-requested,
//!   never substituted: [`SimCore::lockstep_wait`]); real time steps on a ticker of `rate_hz`
//!   with the latest command per robot, counting the ticks it had to skip, and sends `/clock`
//!   half a period after the step's poses.
//! - **Finishing** (lockstep): the last step's poses are re-sent until every controller's status
//!   of that step is in (the record's solver counts), within the command timeout.
//! - **Done**: the node stops; the caller writes the record.
//!
//! From the plan on, the node serves the operator's services ([`crate::operator`]:
//! `/swarm/emergency_stop`, `/swarm/land`, `/swarm/pause`, `/robot_N/go_home`) and latches the
//! operator state on `/swarm/operator_state`. A request changes [`SimCore::operator`] at once and
//! is answered at once; the change applies to the next integration (real time: the next tick;
//! lockstep: the step being waited for, once complete). The run goes on to its end either way,
//! so the record is written.

use super::bag::BagHook;
use super::core::{SimCore, SimOutcome, Wait};
use super::gate::{self, CmdGate, Gated, Gid, NodeWriters, ParticipantInfo};
use super::{Mode, SimOptions};
use crate::bag::recorder::SimBag;
use crate::conv::{battery_state, pose_array, pose_stamped};
use crate::diagnostics::Diagnostics;
use crate::driver::{CallId, Check, Io, NodeCore, Out, TopicKind};
use crate::error::NodeError;
use crate::inbox::{DropKind, Inbox};
use crate::operator::{self, Request};
use crate::params::{as_bool, as_f64, as_i64};
use crate::plan_collector::{PlanCollector, PlanRefused};
use crate::refusal::Refusal;
use crate::time::{earliest, Every, Moment};
use crate::topics;
use coverage_core::battery::{BatteryModel, HomeFlight};
use coverage_core::layer1::Layer1Plan;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, RegionAssignment, RegionStatus};
use coverage_msgs::diagnostic_msgs::DiagnosticArray;
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
use coverage_msgs::rosgraph_msgs::Clock;
use coverage_msgs::sensor_msgs::BatteryState;
use coverage_msgs::std_srvs::{SetBool, SetBoolRequest, Trigger};
use ros2_client::ParameterValue;
use std::time::Duration;

pub enum SimInput {
    Assignment(Box<RegionAssignment>),
    Cmd(usize, TwistStamped, Gid),
    RegionStatus(usize, RegionStatus),
    ControllerStatus(usize, ControllerStatus),
    Discovery(ParticipantInfo),
    /// An operator request on its service.
    Operator(CallId, Request),
}

/// Where the run is.
#[derive(Clone, Debug, PartialEq)]
pub enum Phase {
    WaitingForPlan,
    Starting,
    Running,
    Finishing,
    Done,
}

struct Pubs {
    clock: Out<Clock>,
    /// `/clock` at steps that are multiples of this.
    clock_every: u64,
    poses: Vec<Out<PoseStamped>>,
    all: Out<PoseArray>,
    diagnostics: Out<DiagnosticArray>,
    batteries: Vec<Out<BatteryState>>,
    operator_state: Out<DiagnosticArray>,
}

/// The real-time ticker: due every `period`; a late wake-up skips the ticks it missed
/// (counted), it does not burst them.
#[derive(Clone, Copy, Debug)]
struct Ticker {
    period: Duration,
    next: Moment,
}

impl Ticker {
    fn new(now: Moment, rate_hz: f64) -> Ticker {
        let period = crate::conv::period_from_hz(rate_hz.max(1e-3));
        Ticker { period, next: now + period }
    }

    /// The ticks skipped if due at `now` (then re-armed on the period grid), None if not due.
    fn fire(&mut self, now: Moment) -> Option<u64> {
        if now < self.next {
            return None;
        }
        let late = now.saturating_duration_since(self.next).as_nanos() / self.period.as_nanos().max(1);
        let skipped = late.min(u64::MAX as u128) as u64;
        self.next = self.next + self.period * (skipped.saturating_add(1)).min(u32::MAX as u64) as u32;
        Some(skipped)
    }
}

/// swarm_sim: the run's phases around [`SimCore`].
pub struct SimNode {
    opts: SimOptions,
    phase: Phase,
    plans: PlanCollector,
    core: Option<SimCore>,
    pubs: Option<Pubs>,
    writers: NodeWriters,
    gate: Option<CmdGate>,
    battery_every: u64,
    /// Start-up (plan, step 0) or finishing deadline.
    deadline: Moment,
    resend: Every,
    ticker: Ticker,
    /// Real time: when the `/clock` of the current step is due (half a period after its poses).
    clock_due: Option<Moment>,
    diagnostics: Diagnostics,
    diag_timer: Every,
    waiting_log: Every,
    last_progress: Moment,
    /// The time of the latest callback: the run's wall time when it ends.
    last_now: Moment,
    /// `--bag`: where the recorder starts and where [`NodeCore::finish`] hands it back.
    bag_hook: Option<BagHook>,
    /// The recorder, from the plan on ([`SimBag`]).
    bag: Option<SimBag>,
    /// `--bag`: `/clock` at time 0, advertised at start and sent every [`CLOCK_ZERO_EVERY`] while
    /// waiting for the plan (an allocator on sim time stamps its assignments with it).
    clock_zero: Option<(Out<Clock>, Every)>,
    /// `--bag` in lockstep, the run done: the node ends once the recorder has every message of
    /// the run (the final diagnostics included, before its writer goes) or at this deadline.
    bag_until: Option<Moment>,
}

/// How often a finished lockstep run with `--bag` looks whether the recorder has all of it.
const BAG_POLL: Duration = Duration::from_millis(5);

/// How often `--bag` sends `/clock` at time 0 while waiting for the plan.
pub const CLOCK_ZERO_EVERY: Duration = Duration::from_millis(250);

/// The `/diagnostics` timer's period (a rate of 0 keeps a slow timer whose firings are ignored).
fn diagnostics_period(rate_hz: f64) -> Duration {
    crate::conv::period_from_hz(if rate_hz > 0.0 { rate_hz } else { 1.0 })
}

impl SimNode {
    pub fn new(opts: SimOptions) -> SimNode {
        SimNode {
            phase: Phase::WaitingForPlan,
            plans: PlanCollector::new(opts.expect.clone().map(Into::into)),
            core: None,
            pubs: None,
            writers: NodeWriters::default(),
            gate: None,
            battery_every: 1,
            deadline: Moment::ZERO + opts.startup_timeout,
            resend: Every::starting(Moment::ZERO, opts.resend),
            ticker: Ticker::new(Moment::ZERO, opts.rate_hz),
            clock_due: None,
            diagnostics: Diagnostics::default(),
            diag_timer: Every::now(Moment::ZERO, diagnostics_period(opts.diagnostics_rate_hz)),
            waiting_log: Every::starting(Moment::ZERO, Duration::from_secs(5)),
            last_progress: Moment::ZERO,
            last_now: Moment::ZERO,
            bag_hook: None,
            bag: None,
            clock_zero: None,
            bag_until: None,
            opts,
        }
    }

    /// Records the run into a bag ([`crate::bag`]).
    pub fn with_bag(mut self, hook: BagHook) -> SimNode {
        self.bag_hook = Some(hook);
        self
    }

    pub fn phase(&self) -> &Phase {
        &self.phase
    }

    /// The simulator core, once the plan is known.
    pub fn core(&self) -> Option<&SimCore> {
        self.core.as_ref()
    }

    /// An assignment sample while waiting for the plan.
    fn on_assignment(&mut self, a: RegionAssignment, io: &mut Io<'_, SimInput>) -> Result<(), Refusal> {
        if self.phase != Phase::WaitingForPlan {
            return Ok(());
        }
        match self.plans.take(&a) {
            Ok(Some(plan)) => self.begin(plan, &a, io),
            Ok(None) => {}
            Err(PlanRefused::Assignment(e)) => return Err(e.into()),
            Err(e @ PlanRefused::NotExpected { .. }) => io.fail(NodeError::Usage(e.to_string())),
        }
        Ok(())
    }

    /// The plan is complete (and the one expected): makes the simulator, its endpoints, and publishes step 0.
    fn begin(&mut self, plan: Layer1Plan, first: &RegionAssignment, io: &mut Io<'_, SimInput>) {
        let now = io.now();
        io.learn_plan(first);
        io.learn("max_speed_mps", ParameterValue::Double(plan.control.cbf.max_speed_mps));
        io.learn("robots", ParameterValue::Integer(plan.robots() as i64));
        let o = &self.opts;
        let mut core = match SimCore::new(o.mode, plan, o.duration_s, o.record_every_step, o.keep_trajectory, now) {
            Ok(c) => c,
            Err(e) => {
                io.fail(NodeError::Usage(e.to_string()));
                return;
            }
        };
        if let Some(m) = &self.opts.battery {
            let flight = HomeFlight { dt_s: core.plan.dt_s, ..m.flight };
            core.enable_batteries(BatteryModel { flight, ..m.clone() });
        }
        let (n, l) = (core.n(), core.l());
        if let Some(h) = &self.bag_hook {
            match SimBag::start(&h.ctx, h.dir.clone(), &self.opts, &core) {
                Ok(b) => self.bag = Some(b),
                Err(e) => {
                    io.fail(e);
                    return;
                }
            }
        }
        let q = 1;
        let pubs = Pubs {
            clock: match self.clock_zero.take() {
                Some((o, _)) => o,
                None => io.advertise(topics::CLOCK, q),
            },
            clock_every: self.opts.clock_every.max(1),
            poses: (1..=n).map(|i| io.advertise(&topics::pose(i), q)).collect(),
            all: io.advertise(topics::POSES, q),
            diagnostics: io.advertise(topics::DIAGNOSTICS, q),
            batteries: match &core.battery {
                Some(_) => (1..=n).map(|i| io.advertise(&topics::battery_state(i), l)).collect(),
                None => Vec::new(),
            },
            operator_state: io.advertise(operator::STATE_TOPIC, 1),
        };
        for i in 0..n {
            io.subscribe_with_writer(&topics::cmd_vel(i + 1), q, TopicKind::Ros, Check::DecodeOnly, move |m, w| {
                SimInput::Cmd(i, m, w)
            });
        }
        io.subscribe_each(l, topics::region_status, q, Check::Validate, SimInput::RegionStatus);
        io.subscribe_each(n, topics::controller_status, q, Check::Validate, SimInput::ControllerStatus);
        // Every participant's newest announcement must survive the others' start-up bursts.
        let gate_depth = gate::discovery_info_depth(n + l + 8);
        io.subscribe_with_writer(topics::ROS_DISCOVERY_INFO, gate_depth, TopicKind::Dds, Check::DecodeOnly, |m, _| {
            SimInput::Discovery(m)
        });
        io.serve::<Trigger>(operator::EMERGENCY_STOP, |c, _| SimInput::Operator(c, Request::EmergencyStop));
        io.serve::<Trigger>(operator::LAND, |c, _| SimInput::Operator(c, Request::Land));
        io.serve::<SetBool>(operator::PAUSE, |c, r: SetBoolRequest| SimInput::Operator(c, Request::Pause(r.data)));
        for i in 1..=n {
            io.serve::<Trigger>(&operator::go_home(i), move |c, _| SimInput::Operator(c, Request::GoHome(i)));
        }
        let enforce = self.opts.cmd_from_controller_only;
        if !enforce {
            log::warn!("cmd_from_controller_only is false: any writer on this domain can command the robots");
        }
        self.gate = Some(CmdGate::new((1..=n).map(topics::controller_node).collect(), enforce));
        // Once a simulated second.
        self.battery_every = ((1.0 / core.plan.dt_s).round() as u64).max(1);
        self.pubs = Some(pubs);
        self.core = Some(core);
        self.phase = Phase::Starting;
        self.deadline = now + self.opts.startup_timeout;
        self.resend = Every::starting(now, self.opts.resend);
        self.ticker = Ticker::new(now, self.opts.rate_hz);
        self.publish_step(io, true);
        self.publish_batteries(0, io);
        self.publish_operator_state(io);
    }

    /// The latched operator state.
    fn publish_operator_state(&self, io: &mut Io<'_, SimInput>) {
        let (Some(c), Some(p)) = (&self.core, &self.pubs) else { return };
        io.publish(p.operator_state, c.operator.to_msg(c.clock.stamp(c.k)));
    }

    /// An operator request: the state changes at once (the next integration applies it), the
    /// reply says what was done; a change is logged and published.
    fn on_operator(&mut self, call: CallId, req: Request, io: &mut Io<'_, SimInput>) {
        let Some(core) = self.core.as_mut() else { return };
        let reply = core.operator.apply(req);
        let service = req.service();
        if reply.changed {
            log::warn!("{service}: {} (step {} on); {}", reply.message, core.k, core.operator.describe());
            self.publish_operator_state(io);
        } else {
            log::info!("{service}: {} (success: {})", reply.message, reply.success);
        }
        match req {
            Request::Pause(_) => io.respond::<SetBool>(call, reply.set_bool()),
            _ => io.respond::<Trigger>(call, reply.trigger()),
        };
    }

    /// Step k's poses: `/swarm/poses` first (what the density servers, the next hop, wait for),
    /// `/clock` too if `with_clock`, then every `/robot_N/pose`.
    fn publish_step(&self, io: &mut Io<'_, SimInput>, with_clock: bool) {
        let (Some(c), Some(p)) = (&self.core, &self.pubs) else { return };
        let stamp = c.clock.stamp(c.k);
        io.publish(p.all, pose_array(&c.pos, stamp));
        if with_clock {
            self.publish_clock(io);
        }
        for (&o, x) in p.poses.iter().zip(&c.pos) {
            io.publish(o, pose_stamped(*x, stamp));
        }
    }

    /// `/clock` at the current step, if it is one of the `clock_every` steps.
    fn publish_clock(&self, io: &mut Io<'_, SimInput>) {
        let (Some(c), Some(p)) = (&self.core, &self.pubs) else { return };
        if c.k.is_multiple_of(p.clock_every) {
            io.publish(p.clock, Clock { clock: c.clock.stamp(c.k) });
        }
    }

    fn publish_batteries(&self, k: u64, io: &mut Io<'_, SimInput>) {
        let (Some(c), Some(p)) = (&self.core, &self.pubs) else { return };
        if let Some(b) = c.battery.as_ref().filter(|_| k.is_multiple_of(self.battery_every)) {
            for (i, &o) in p.batteries.iter().enumerate() {
                io.publish(o, battery_state(&b.model, b.energy_j[i], b.landed[i], i + 1, c.clock.stamp(k)));
            }
        }
    }

    /// Commands through the gate: to the simulator, or refused on the robot's topic.
    fn on_cmd(&mut self, gated: Vec<Gated>, io: &mut Io<'_, SimInput>) {
        let now = io.now();
        let Some(core) = self.core.as_mut() else { return };
        for g in gated {
            let (robot, r) = match g {
                Gated::Pass(i, m) => (i, core.on_cmd(i, &m, now)),
                Gated::Foreign { robot, writer, node } => (
                    robot,
                    Err(Refusal::ForeignWriter {
                        writer: writer.to_string(),
                        node,
                        expected: topics::controller_node(robot + 1),
                    }),
                ),
                Gated::Displaced { robot, writer } => (
                    robot,
                    Err(Refusal::UnannouncedWriter {
                        writer: writer.to_string(),
                        expected: topics::controller_node(robot + 1),
                    }),
                ),
            };
            if let Err(e) = r {
                io.drop(&topics::cmd_vel(robot + 1), &e);
            }
        }
    }

    /// After an input: a complete lockstep step advances; while finishing, the final statuses end
    /// the run.
    fn after_input(&mut self, io: &mut Io<'_, SimInput>) {
        let Some(core) = &self.core else { return };
        match self.phase {
            Phase::Finishing if core.final_statuses_in() => self.done(io),
            Phase::Starting | Phase::Running if self.opts.mode == Mode::Lockstep && core.complete() => {
                if self.bag.is_some() {
                    let k = core.k;
                    self.bag_diagnostics(io);
                    if !self.bag.as_ref().is_some_and(|b| b.may_leave(k)) {
                        // Step 0's re-sends go on until the recorder has all of it.
                        return;
                    }
                }
                self.step(io)
            }
            Phase::Starting if self.opts.mode == Mode::Realtime && core.all_commanded() => {
                self.phase = Phase::Running;
                self.ticker = Ticker::new(io.now(), self.opts.rate_hz);
                log::info!("every robot answered step 0: real-time stepping at {} Hz", self.opts.rate_hz);
            }
            _ => {}
        }
    }

    /// The current step is complete (lockstep) or its tick came (real time): record it, then
    /// integrate and publish the next one.
    fn step(&mut self, io: &mut Io<'_, SimInput>) {
        let now = io.now();
        self.phase = Phase::Running;
        let core = self.core.as_mut().expect("stepping once running");
        let more = core.record_step();
        if self.opts.progress && now.saturating_duration_since(self.last_progress) >= Duration::from_secs(1) {
            self.last_progress = now;
            let t = core.k as f64 * core.plan.dt_s;
            io.progress(format!(
                "t = {t:7.2} s  ζ = {:.4}  ({:.1}× real time)",
                coverage_core::world::zeta(&core.zeta_parts).0,
                t / now.since_origin().as_secs_f64().max(1e-9)
            ));
        }
        if !more {
            if self.opts.mode == Mode::Realtime || core.final_statuses_in() {
                self.done(io);
                return;
            }
            // Lockstep: re-send the final step so every controller reports its final counts.
            self.phase = Phase::Finishing;
            self.deadline = now + self.opts.cmd_timeout;
            self.resend = Every::starting(now, self.opts.resend);
            self.publish_step(io, false);
            return;
        }
        if self.clock_due.take().is_some() {
            // More than half a period late: the previous step's /clock still goes out, before
            // this step's poses.
            self.publish_clock(io);
        }
        let core = self.core.as_mut().expect("stepping once running");
        let k = core.advance(self.opts.cmd_timeout, now);
        self.publish_step(io, self.opts.mode == Mode::Lockstep);
        self.publish_batteries(k, io);
        if self.opts.mode == Mode::Realtime {
            self.clock_due = Some(now + self.ticker.period / 2);
        }
    }

    fn done(&mut self, io: &mut Io<'_, SimInput>) {
        self.phase = Phase::Done;
        if let (Some(b), Some(core), Some(p)) = (self.bag.as_mut(), &self.core, &self.pubs) {
            let (malformed, foreign) = (io.dropped(None), io.dropped(Some(DropKind::ForeignWriter)));
            if let Some(d) = b.final_diagnostics(core, malformed, foreign) {
                io.publish(p.diagnostics, d);
            }
            if b.lockstep() && core.out.completed && !b.has_all(core.steps) && !b.stopped() {
                self.bag_until = Some(io.now() + self.opts.lockstep_timeout);
                return;
            }
        }
        io.stop();
    }

    /// `--bag`: the run is done and waits for the recorder.
    fn on_bag_wait(&mut self, io: &mut Io<'_, SimInput>) {
        let Some(until) = self.bag_until else { return };
        let (Some(b), Some(core)) = (&self.bag, &self.core) else { return };
        if b.has_all(core.steps) || b.stopped() || io.now() >= until {
            if io.now() >= until {
                log::warn!(
                    "bag: the recorder did not get every message of the run within {:?}",
                    self.opts.lockstep_timeout
                );
            }
            self.bag_until = None;
            io.stop();
        }
    }

    /// `--bag` in lockstep: the sim-time `/diagnostics` of the complete current step, if due.
    fn bag_diagnostics(&mut self, io: &mut Io<'_, SimInput>) {
        let (Some(b), Some(core), Some(p)) = (self.bag.as_mut(), &self.core, &self.pubs) else { return };
        let (malformed, foreign) = (io.dropped(None), io.dropped(Some(DropKind::ForeignWriter)));
        if let Some(d) = b.diagnostics(core, malformed, foreign) {
            io.publish(p.diagnostics, d);
        }
    }

    /// Whether `/diagnostics` follows sim time (`--bag` in lockstep) instead of its wall timer.
    fn sim_time_diagnostics(&self) -> bool {
        self.bag.as_ref().is_some_and(|b| b.sim_time_diagnostics())
    }

    fn publish_diagnostics(&mut self, io: &mut Io<'_, SimInput>) {
        let (Some(core), Some(p)) = (&self.core, &self.pubs) else { return };
        let mut h = core.health(self.opts.mode.as_str(), self.opts.cmd_timeout, io.now(), io.dropped(None));
        h.foreign_cmds = io.dropped(Some(DropKind::ForeignWriter));
        io.publish(p.diagnostics, self.diagnostics.build(&h, core.clock.stamp(core.k)));
    }

    /// The resend timer fired.
    fn on_resend(&mut self, io: &mut Io<'_, SimInput>) {
        let now = io.now();
        let Some(core) = self.core.as_mut() else { return };
        match (&self.phase, self.opts.mode) {
            (Phase::Running, Mode::Lockstep) => {
                // Re-request the step until every answer is in; never substitute.
                let o = &self.opts;
                match core.lockstep_wait(now, o.resend, o.cmd_timeout, o.lockstep_timeout) {
                    Wait::Nothing => {}
                    Wait::Resend => self.publish_step(io, false),
                    Wait::Fail(suspects) => {
                        let msg = core.failure_message(&suspects, core.waited(now), |t| io.publisher_count(t) > 0);
                        io.fail(NodeError::Run(msg));
                    }
                }
            }
            (Phase::Starting, Mode::Lockstep) if self.bag.is_some() => {
                // The recorder may have matched after step 0 went out: all of it again.
                self.publish_step(io, true);
                self.publish_batteries(0, io);
            }
            (Phase::Starting, Mode::Lockstep) | (Phase::Finishing, _) => self.publish_step(io, true),
            (Phase::Starting, Mode::Realtime) if !core.all_commanded() => self.publish_step(io, true),
            _ => {}
        }
    }

    /// The start-up or finishing deadline passed.
    fn on_deadline(&mut self, io: &mut Io<'_, SimInput>) {
        match (&self.phase, &self.core) {
            (Phase::WaitingForPlan, _) => io.fail(NodeError::Run(format!(
                "start-up: no complete set of region assignments on {} within {:?} (is task_allocator running on \
                 this ROS_DOMAIN_ID?)",
                topics::ASSIGNMENTS,
                self.opts.startup_timeout
            ))),
            (Phase::Starting, Some(core)) if core.complete() && self.bag.is_some() => {
                io.fail(NodeError::Run(format!(
                    "start-up: every node answered step 0, but the bag recorder did not receive every message of \
                     step 0 within {:?}",
                    self.opts.startup_timeout
                )));
            }
            (Phase::Starting, Some(core)) => {
                let (robots, regions) = core.missing();
                io.fail(NodeError::Run(format!(
                    "start-up: no answer to step 0 within {:?} from robots {robots:?} / regions {regions:?} (are \
                     their controllers and density servers running on this ROS_DOMAIN_ID?)",
                    self.opts.startup_timeout
                )));
            }
            (Phase::Finishing, Some(core)) => {
                let steps = core.steps;
                let missing: Vec<usize> = (0..core.n())
                    .filter(|&i| core.last_ctl[i].as_ref().is_none_or(|c| c.step != steps))
                    .map(|i| i + 1)
                    .collect();
                log::warn!(
                    "robots {missing:?}: no controller status of the final step within {:?}: their solver counts \
                     in the record are the latest received",
                    self.opts.cmd_timeout
                );
                self.done(io);
            }
            _ => {}
        }
    }

    fn deadline_armed(&self) -> bool {
        matches!(self.phase, Phase::WaitingForPlan | Phase::Starting | Phase::Finishing)
    }

    fn resend_armed(&self) -> bool {
        match self.phase {
            Phase::Starting | Phase::Finishing => true,
            Phase::Running => self.opts.mode == Mode::Lockstep,
            _ => false,
        }
    }
}

impl NodeCore for SimNode {
    type Input = SimInput;
    type Refusal = Refusal;
    type Outcome = Result<SimOutcome, NodeError>;

    fn start(&mut self, io: &mut Io<'_, SimInput>) {
        if self.opts.ros.use_sim_time {
            log::warn!("use_sim_time is ignored by swarm_sim: it is the /clock source");
        }
        io.subscribe(topics::ASSIGNMENTS, 64, Check::Validate, |a| SimInput::Assignment(Box::new(a)));
        let now = io.now();
        if self.bag_hook.is_some() {
            let out = io.advertise(topics::CLOCK, 1);
            io.publish(out, Clock { clock: coverage_msgs::builtin_interfaces::Time::ZERO });
            self.clock_zero = Some((out, Every::starting(now, CLOCK_ZERO_EVERY)));
        }
        self.deadline = now + self.opts.startup_timeout;
        self.waiting_log = Every::starting(now, self.waiting_log.period);
        self.diag_timer = Every::now(now, self.diag_timer.period);
    }

    fn on_input(&mut self, input: SimInput, io: &mut Io<'_, SimInput>) -> Result<(), Refusal> {
        self.last_now = io.now();
        let r = match input {
            SimInput::Assignment(a) => return self.on_assignment(*a, io),
            SimInput::Cmd(i, m, w) => {
                let gated = match self.gate.as_mut() {
                    Some(g) => g.on_cmd(i, w, m, &self.writers),
                    None => return Ok(()),
                };
                self.on_cmd(gated, io);
                Ok(())
            }
            SimInput::Discovery(info) => match self.writers.update(&info) {
                Ok(moved) => {
                    for name in moved {
                        log::warn!(
                            "node {name} is now in another DDS participant (a restart, or a second node of that \
                             name): commands are taken from its newest participant"
                        );
                    }
                    let released = self.gate.as_mut().map(|g| g.release(&self.writers)).unwrap_or_default();
                    self.on_cmd(released, io);
                    Ok(())
                }
                Err(e) => Err(e.into()),
            },
            SimInput::RegionStatus(j, m) => {
                if let Some(c) = self.core.as_mut() {
                    c.on_region_status(j, &m);
                }
                Ok(())
            }
            SimInput::ControllerStatus(i, m) => {
                if let Some(c) = self.core.as_mut() {
                    c.on_ctl_status(i, m);
                }
                Ok(())
            }
            SimInput::Operator(call, req) => {
                self.on_operator(call, req, io);
                Ok(())
            }
        };
        self.after_input(io);
        r
    }

    fn on_param(&mut self, name: &str, v: &ParameterValue, io: &mut Io<'_, SimInput>) {
        let o = &mut self.opts;
        match name {
            "rate_hz" => {
                o.rate_hz = as_f64(v).unwrap_or(o.rate_hz);
                self.ticker = Ticker::new(io.now(), o.rate_hz);
            }
            "cmd_timeout_ms" => {
                o.cmd_timeout = as_i64(v).map_or(o.cmd_timeout, |ms| Duration::from_millis(ms.max(1) as u64))
            }
            "progress" => o.progress = as_bool(v).unwrap_or(o.progress),
            "diagnostics_rate_hz" => {
                o.diagnostics_rate_hz = as_f64(v).unwrap_or(o.diagnostics_rate_hz);
                self.diag_timer = Every::now(io.now(), diagnostics_period(o.diagnostics_rate_hz));
            }
            _ => {}
        }
    }

    fn next_wake(&self) -> Option<Moment> {
        let realtime_running = self.phase == Phase::Running && self.opts.mode == Mode::Realtime;
        earliest([
            (self.phase == Phase::WaitingForPlan).then(|| self.waiting_log.next()),
            self.clock_zero.as_ref().map(|(_, e)| e.next()),
            self.bag_until.map(|u| (self.last_now + BAG_POLL).min(u)),
            self.core.as_ref().map(|_| self.diag_timer.next()),
            self.resend_armed().then(|| self.resend.next()),
            self.deadline_armed().then_some(self.deadline),
            self.clock_due,
            realtime_running.then_some(self.ticker.next),
        ])
    }

    fn on_wake(&mut self, io: &mut Io<'_, SimInput>) {
        let now = io.now();
        self.last_now = now;
        if self.bag_until.is_some() {
            self.on_bag_wait(io);
            return;
        }
        if self.phase == Phase::WaitingForPlan && self.waiting_log.fire(now) {
            log::info!("waiting for the region assignments on {}", topics::ASSIGNMENTS);
        }
        if let Some((out, every)) = self.clock_zero.as_mut() {
            if every.fire(now) {
                let out = *out;
                io.publish(out, Clock { clock: coverage_msgs::builtin_interfaces::Time::ZERO });
            }
        }
        if self.core.is_some()
            && self.diag_timer.fire(now)
            && self.opts.diagnostics_rate_hz > 0.0
            && !self.sim_time_diagnostics()
        {
            self.publish_diagnostics(io);
        }
        if self.resend_armed() && self.resend.fire(now) {
            self.on_resend(io);
        }
        if self.deadline_armed() && now >= self.deadline {
            self.on_deadline(io);
            return;
        }
        if self.clock_due.is_some_and(|t| now >= t) {
            self.clock_due = None;
            self.publish_clock(io);
        }
        if self.phase == Phase::Running && self.opts.mode == Mode::Realtime {
            if let Some(skipped) = self.ticker.fire(now) {
                if let Some(c) = self.core.as_mut() {
                    c.out.missed_ticks += skipped;
                }
                self.step(io);
            }
        }
    }

    fn finish(self, inbox: &Inbox) -> Result<SimOutcome, NodeError> {
        if let (Some(h), Some(b)) = (&self.bag_hook, self.bag) {
            *h.handed.lock().unwrap_or_else(|e| e.into_inner()) = Some(b);
        }
        let Some(core) = self.core else {
            return Err(NodeError::Run("stopped before the assignments arrived".into()));
        };
        if let Some(g) = self.gate.as_ref().filter(|g| !g.holding().is_empty()) {
            log::warn!("robots {:?}: a command from a writer no participant announced was never taken", g.holding());
        }
        let mut out = core.finish(self.last_now.since_origin());
        out.malformed = inbox.dropped();
        out.foreign_cmds = inbox.dropped_of_kind(DropKind::ForeignWriter);
        Ok(out)
    }
}

/// The diagnostics' view of the run at `now`.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::assignment::assignment_messages;
    use crate::conv::twist_stamped;
    use crate::driver::testing::Harness;
    use coverage_core::geom::Vec2;
    use coverage_msgs::builtin_interfaces::Time;

    fn at_ms(ms: u64) -> Moment {
        Moment::from_origin(Duration::from_millis(ms))
    }

    /// swarm_sim on the paper's ℓ = 3 plan, with the plan's assignments delivered at t = 0.
    fn started(opts: SimOptions) -> (Harness<SimNode>, Layer1Plan) {
        let (_, _, plan) = crate::test_support::paper(3, 0);
        let mut h = Harness::start(SimNode::new(SimOptions { cmd_from_controller_only: false, ..opts }), Moment::ZERO);
        for a in assignment_messages(&plan, Time::ZERO) {
            h.input(SimInput::Assignment(Box::new(a)), Moment::ZERO).unwrap();
        }
        (h, plan)
    }

    /// The stamp of the latest `/swarm/poses` (the step the sim waits for), draining the rest.
    fn latest_poses_stamp(h: &mut Harness<SimNode>) -> Option<Time> {
        h.io.take::<PoseArray>(topics::POSES).last().map(|p| p.header.stamp)
    }

    /// Every robot and region answers the step stamped `stamp`, step `k`, at `now`.
    fn answer(h: &mut Harness<SimNode>, plan: &Layer1Plan, k: u64, stamp: Time, now: Moment) {
        for j in 0..plan.l() {
            let s = RegionStatus { step: k, region_index: j as u32 + 1, ..RegionStatus::default() };
            h.input(SimInput::RegionStatus(j, s), now).unwrap();
        }
        for i in 0..plan.robots() {
            let cmd = twist_stamped(Vec2::new(0.1, 0.0), stamp);
            h.input(SimInput::Cmd(i, cmd, Gid::new([i as u8; 16])), now).unwrap();
        }
    }

    fn statuses(h: &mut Harness<SimNode>, plan: &Layer1Plan, step: u64, now: Moment) {
        for i in 0..plan.robots() {
            let s = ControllerStatus { robot_id: i as u32 + 1, step, ..ControllerStatus::default() };
            h.input(SimInput::ControllerStatus(i, s), now).unwrap();
        }
    }

    fn failure(h: &Harness<SimNode>) -> String {
        match &h.io.stopped {
            Some(Err(e)) => e.to_string(),
            other => panic!("expected a failure, got {other:?}"),
        }
    }

    #[test]
    fn without_a_plan_the_startup_deadline_fails_the_run() {
        let opts = SimOptions { startup_timeout: Duration::from_secs(3), ..SimOptions::default() };
        let mut h = Harness::start(SimNode::new(opts), Moment::ZERO);
        h.run_until(at_ms(2_900));
        assert!(h.io.stopped.is_none(), "stopped before the start-up timeout");
        assert_eq!(h.core.phase(), &Phase::WaitingForPlan);
        h.run_until(at_ms(3_100));
        let e = failure(&h);
        assert!(e.contains("no complete set of region assignments"), "{e}");
        assert!(h.finish().is_err(), "no record without a plan");
    }

    #[test]
    fn step_0_is_resent_until_the_startup_deadline_names_the_silent_robots() {
        let opts = SimOptions {
            startup_timeout: Duration::from_secs(2),
            resend: Duration::from_millis(250),
            ..SimOptions::default()
        };
        let (mut h, plan) = started(opts);
        assert_eq!(h.core.phase(), &Phase::Starting);
        let stamp = latest_poses_stamp(&mut h).expect("step 0's poses at once");
        // Every region and every robot but the last answers step 0.
        for j in 0..plan.l() {
            let s = RegionStatus { step: 0, region_index: j as u32 + 1, ..RegionStatus::default() };
            h.input(SimInput::RegionStatus(j, s), at_ms(10)).unwrap();
        }
        let n = plan.robots();
        for i in 0..n - 1 {
            h.input(SimInput::Cmd(i, twist_stamped(Vec2::new(0.0, 0.0), stamp), Gid::new([1; 16])), at_ms(10)).unwrap();
        }
        assert_eq!(h.core.phase(), &Phase::Starting, "one robot has not answered");
        h.run_until(at_ms(1_900));
        let resent = h.io.take::<PoseArray>(topics::POSES);
        assert!((6..=8).contains(&resent.len()), "step 0 re-sent every 250 ms: {} times", resent.len());
        assert!(resent.iter().all(|p| p.header.stamp == stamp), "only step 0 is re-sent");
        assert!(h.io.stopped.is_none());
        h.run_until(at_ms(2_100));
        let e = failure(&h);
        assert!(e.contains(&format!("robots [{n}]")) && e.contains("regions []"), "{e}");
    }

    #[test]
    fn lockstep_steps_on_complete_answers_and_finishes_on_the_final_statuses() {
        let (mut h, plan) = started(SimOptions { duration_s: 0.06, ..SimOptions::default() });
        let steps = 3;
        let mut now = 0;
        // Steps 0..steps-1 are applied; the answers to step `steps` complete the run.
        for k in 0..=steps {
            let stamp = latest_poses_stamp(&mut h).expect("the step's poses");
            assert_eq!(h.core.core().unwrap().k, k);
            now += 5;
            answer(&mut h, &plan, k, stamp, at_ms(now));
        }
        // The last step is applied; the sim re-sends it until every controller reports it.
        assert_eq!(h.core.phase(), &Phase::Finishing);
        assert!(h.io.stopped.is_none());
        h.run_until(at_ms(now + 600));
        assert!(latest_poses_stamp(&mut h).is_some(), "the final step is re-sent while finishing");
        statuses(&mut h, &plan, steps - 1, at_ms(now + 700));
        assert_eq!(h.core.phase(), &Phase::Finishing, "statuses of an earlier step do not end the run");
        statuses(&mut h, &plan, steps, at_ms(now + 710));
        assert_eq!(h.core.phase(), &Phase::Done);
        assert!(matches!(h.io.stopped, Some(Ok(()))));
        let out = h.finish().expect("a record");
        assert_eq!(out.steps, steps);
        assert!(out.completed);
        assert_eq!(out.cmd_timeouts, 0);
        // Every robot moved 0.1 m/s for three steps of 20 ms.
        let travel: Vec<f64> = out.record.travel_m.clone();
        assert!(travel.iter().all(|t| (t - 0.006).abs() < 1e-9), "{travel:?}");
    }

    #[test]
    fn finishing_ends_at_the_command_timeout_without_the_final_statuses() {
        let opts = SimOptions { duration_s: 0.02, cmd_timeout: Duration::from_millis(500), ..SimOptions::default() };
        let (mut h, plan) = started(opts);
        for k in 0..=1 {
            let stamp = latest_poses_stamp(&mut h).unwrap();
            answer(&mut h, &plan, k, stamp, at_ms(5 + k));
        }
        assert_eq!(h.core.phase(), &Phase::Finishing);
        h.run_until(at_ms(400));
        assert!(h.io.stopped.is_none());
        h.run_until(at_ms(600));
        assert!(matches!(h.io.stopped, Some(Ok(()))), "finishing gives up after the command timeout, cleanly");
        assert_eq!(h.finish().unwrap().steps, 1);
    }

    #[test]
    fn real_time_counts_the_ticks_a_late_wake_up_missed() {
        let opts = SimOptions { mode: Mode::Realtime, rate_hz: 50.0, duration_s: 10.0, ..SimOptions::default() };
        let (mut h, plan) = started(opts);
        let stamp = latest_poses_stamp(&mut h).unwrap();
        for i in 0..plan.robots() {
            h.input(SimInput::Cmd(i, twist_stamped(Vec2::new(0.0, 0.0), stamp), Gid::new([2; 16])), at_ms(1)).unwrap();
        }
        assert_eq!(h.core.phase(), &Phase::Running, "every robot answered step 0");
        // On time: ticks at 21, 41, 61 ms step the sim without a miss.
        for t in [21, 41, 61] {
            h.run_until(at_ms(t));
        }
        assert_eq!(h.core.core().unwrap().k, 3);
        assert_eq!(h.core.core().unwrap().out.missed_ticks, 0);
        // The next wake-up comes 5 periods late (at 181 ms instead of 81): one step, 5 ticks missed.
        h.wake(at_ms(181));
        let c = h.core.core().unwrap();
        assert_eq!((c.k, c.out.missed_ticks), (4, 5));
        assert_eq!(h.core.next_wake().map(|w| w > at_ms(181)), Some(true), "re-armed on the period grid, no burst");
    }

    // Operator services.

    use crate::operator::HOME_TOLERANCE_M;
    use coverage_msgs::diagnostic_msgs::DiagnosticArray as StateMsg;
    use coverage_msgs::std_srvs::{SetBoolResponse, TriggerRequest, TriggerResponse};

    /// Real time at 50 Hz, every robot answered step 0 at 1 ms: running, ticks at 21, 41, … ms.
    fn running_real_time() -> (Harness<SimNode>, Layer1Plan) {
        let opts = SimOptions { mode: Mode::Realtime, rate_hz: 50.0, duration_s: 60.0, ..SimOptions::default() };
        let (mut h, plan) = started(opts);
        let stamp = latest_poses_stamp(&mut h).unwrap();
        for i in 0..plan.robots() {
            h.input(SimInput::Cmd(i, twist_stamped(Vec2::new(0.0, 0.0), stamp), Gid::new([3; 16])), at_ms(1)).unwrap();
        }
        assert_eq!(h.core.phase(), &Phase::Running);
        (h, plan)
    }

    /// Ticks `from..from + ticks` (tick j at 21 + 20·j ms), every robot commanded `u(i)` before
    /// each; the positions after each tick.
    fn ticks(h: &mut Harness<SimNode>, from: u64, count: u64, u: impl Fn(usize) -> Vec2) -> Vec<Vec<Vec2>> {
        let mut out = Vec::new();
        for j in from..from + count {
            let t = at_ms(21 + 20 * j);
            let (n, stamp) = {
                let c = h.core.core().unwrap();
                (c.n(), c.clock.stamp(c.k))
            };
            for i in 0..n {
                h.input(SimInput::Cmd(i, twist_stamped(u(i), stamp), Gid::new([3; 16])), t).unwrap();
            }
            h.run_until(t);
            out.push(h.core.core().unwrap().pos.clone());
        }
        out
    }

    fn trigger(h: &mut Harness<SimNode>, service: &str, tick: u64) -> TriggerResponse {
        // Between two ticks.
        h.call::<Trigger>(service, TriggerRequest::default(), at_ms(31 + 20 * tick)).unwrap().expect("answered at once")
    }

    fn pause(h: &mut Harness<SimNode>, data: bool, tick: u64) -> SetBoolResponse {
        h.call::<SetBool>(operator::PAUSE, SetBoolRequest { data }, at_ms(31 + 20 * tick)).unwrap().expect("answered")
    }

    fn latest_state(h: &mut Harness<SimNode>) -> String {
        h.io.take::<StateMsg>(operator::STATE_TOPIC).last().expect("a state sample").status[0].message.clone()
    }

    #[test]
    fn the_operator_services_are_served_from_the_plan_on_and_the_state_is_latched() {
        let (mut h, plan) = started(SimOptions::default());
        for s in [operator::EMERGENCY_STOP, operator::LAND, operator::PAUSE] {
            assert!(h.io.serves(s), "{s}");
        }
        assert!((1..=plan.robots()).all(|i| h.io.serves(&operator::go_home(i))));
        assert!(!h.io.serves(&operator::go_home(plan.robots() + 1)));
        assert_eq!(latest_state(&mut h), "normal", "the initial state is published with step 0");
    }

    #[test]
    fn emergency_stop_zeroes_every_robot_for_good_and_the_run_still_ends() {
        let opts = SimOptions { mode: Mode::Realtime, rate_hz: 50.0, duration_s: 2.0, ..SimOptions::default() };
        let (mut h, plan) = started(opts);
        let stamp = latest_poses_stamp(&mut h).unwrap();
        for i in 0..plan.robots() {
            h.input(SimInput::Cmd(i, twist_stamped(Vec2::new(0.0, 0.0), stamp), Gid::new([3; 16])), at_ms(1)).unwrap();
        }
        let moving = ticks(&mut h, 0, 5, |_| Vec2::new(0.2, 0.1));
        assert_ne!(moving[3], moving[4], "the controllers' commands move the robots");
        let r = trigger(&mut h, operator::EMERGENCY_STOP, 4);
        assert!(r.success && r.message.contains("emergency stop"), "{r:?}");
        assert_eq!(latest_state(&mut h), "emergency_stopped");
        let still = ticks(&mut h, 5, 20, |i| Vec2::new(0.3, -0.2 * i as f64));
        assert!(still.iter().all(|p| *p == moving[4]), "no robot moves after the emergency stop");
        assert!(h.core.core().unwrap().robots.iter().all(|r| r.speed_mps == 0.0));
        // Final: nothing resumes or lands it.
        assert!(!pause(&mut h, false, 25).success);
        assert!(!trigger(&mut h, operator::LAND, 25).success);
        assert!(!trigger(&mut h, &operator::go_home(1), 25).success);
        assert!(ticks(&mut h, 26, 5, |_| Vec2::new(0.3, 0.3)).iter().all(|p| *p == moving[4]));
        assert!(trigger(&mut h, operator::EMERGENCY_STOP, 30).success, "a second stop is a success, no change");
        // The run goes on to its end (2 s = 100 steps) and writes its record.
        h.run_until(at_ms(3_000));
        assert!(matches!(h.io.stopped, Some(Ok(()))), "{:?}", h.io.stopped);
        let out = h.finish().unwrap();
        assert!(out.completed && out.steps == 100, "{} steps", out.steps);
    }

    #[test]
    fn pause_holds_every_robot_until_resume() {
        let (mut h, _) = running_real_time();
        let u = |_| Vec2::new(0.1, 0.1);
        let before = ticks(&mut h, 0, 3, u);
        let r = pause(&mut h, true, 2);
        assert!(r.success && r.message.contains("paused"), "{r:?}");
        assert_eq!(latest_state(&mut h), "paused");
        let held = ticks(&mut h, 3, 10, u);
        assert!(held.iter().all(|p| *p == before[2]), "paused robots hold in place");
        assert!(!pause(&mut h, true, 12).message.is_empty());
        let r = pause(&mut h, false, 12);
        assert!(r.success && r.message.contains("resumed"), "{r:?}");
        assert_eq!(latest_state(&mut h), "normal");
        let after = ticks(&mut h, 13, 2, u);
        let d = after[0][0] - before[2][0];
        assert!((d - Vec2::new(0.002, 0.002)).norm() < 1e-9, "resumed: one step of the controllers' 0.1 m/s: {d:?}");
    }

    /// Moves every robot away from its base for 1 s at `away`, then calls `service` and runs
    /// 10 s of ticks with the controllers still commanding `away`; the positions of each tick.
    fn away_then(service: &str) -> (Harness<SimNode>, Layer1Plan, Vec<Vec<Vec2>>, Vec<Vec2>) {
        let (mut h, plan) = running_real_time();
        let away = |i: usize| Vec2::new(if i.is_multiple_of(2) { 0.8 } else { -0.8 }, 0.2);
        let out = ticks(&mut h, 0, 50, away);
        let left = out[49].clone();
        assert!(left.iter().zip(&plan.bases).all(|(p, b)| (p - b).norm() > 0.2), "every robot left its base");
        let r = trigger(&mut h, service, 49);
        assert!(r.success, "{r:?}");
        assert!(!h.io.take::<StateMsg>(operator::STATE_TOPIC).is_empty(), "the state is published");
        let home = ticks(&mut h, 50, 500, away);
        (h, plan, home, left)
    }

    #[test]
    fn land_flies_every_robot_to_its_base_at_the_actuator_limit_and_holds_it_there() {
        let (h, plan, home, left) = away_then(operator::LAND);
        let umax = plan.control.cbf.max_speed_mps;
        let dt = plan.dt_s;
        let first = home[0].iter().zip(&left).map(|(a, b)| (a - b).norm());
        assert!(first.into_iter().all(|d| (d - umax * dt).abs() < 1e-9), "far from home: at the actuator limit");
        let mut prev = left;
        for p in &home {
            for (a, b) in p.iter().zip(&prev) {
                assert!((a - b).norm() <= umax * dt + 1e-9, "at most the actuator limit per step");
            }
            prev.clone_from(p);
        }
        let last = &home[home.len() - 1];
        for (i, (p, b)) in last.iter().zip(&plan.bases).enumerate() {
            assert!((p - b).norm() <= HOME_TOLERANCE_M, "robot {}: {:.3} m from its base", i + 1, (p - b).norm());
        }
        assert_eq!(home[home.len() - 100], *last, "at the base, held at zero whatever the controllers send");
        assert_eq!(h.core.core().unwrap().operator.mode, operator::Mode::Landing);
    }

    #[test]
    fn go_home_returns_that_robot_alone() {
        let (_, plan, home, left) = away_then(&operator::go_home(2));
        let last = &home[home.len() - 1];
        assert!((last[1] - plan.bases[1]).norm() <= HOME_TOLERANCE_M, "robot 2 is home");
        assert_eq!(home[home.len() - 100][1], last[1], "and holds there");
        for i in [0, 2] {
            assert!((last[i] - plan.bases[i]).norm() > (left[i] - plan.bases[i]).norm(), "robot {} flies on", i + 1);
        }
    }

    #[test]
    fn lockstep_applies_a_request_to_the_step_being_waited_for() {
        let (mut h, plan) = started(SimOptions { duration_s: 1.0, ..SimOptions::default() });
        for k in 0..3 {
            let stamp = latest_poses_stamp(&mut h).unwrap();
            answer(&mut h, &plan, k, stamp, at_ms(5 * (k + 1)));
        }
        let at3 = h.core.core().unwrap().pos.clone();
        assert_eq!(h.core.core().unwrap().k, 3);
        let r = h.call::<Trigger>(operator::EMERGENCY_STOP, TriggerRequest::default(), at_ms(16)).unwrap().unwrap();
        assert!(r.success);
        for k in 3..6 {
            let stamp = latest_poses_stamp(&mut h).unwrap();
            answer(&mut h, &plan, k, stamp, at_ms(20 + 5 * k));
        }
        let c = h.core.core().unwrap();
        assert_eq!(c.k, 6, "lockstep goes on stepping");
        assert_eq!(c.pos, at3, "from the step being waited for on, every command is zero");
    }
}
