//! `crazyflie_bridge`'s run as a state machine ([`Phase`]), a [`NodeCore`] around [`Flight`]
//! (the vehicles) and [`SimCore`] (the mission's steps, commands and record, as `swarm_sim`
//! keeps them in real time):
//!
//! - **WaitingForPlan**: the allocator's assignments (one complete plan version) and a pose of
//!   every robot, within the start-up timeout; the robots of `crazyflies.yaml` must be the
//!   plan's team at the plan's bases.
//! - **TakingOff**: every robot climbs to its altitude; each is flying once there, or left out.
//! - **Starting**: step 0 (the measured positions) is published and re-sent every `resend` until
//!   every robot's controller has answered it, within the start-up timeout.
//! - **Covering**: step k is published at sim time t₀ + k·dt (stamped k·dt, the step protocol of
//!   `swarm_sim`'s real-time mode) with the measured positions; the setpoints follow each
//!   robot's latest command.
//! - **Landing**: every robot descends; once all are down, each is told its setpoint stream
//!   ended (`notify_setpoints_stop`), and the node ends.

use super::flight::{Command, Flight, FlightEvent, Setpoint, P3};
use super::{BridgeOptions, BridgeOutcome, PoseSource};
use crate::conv::{pose_array, pose_stamped};
use crate::driver::{CallId, Check, ClientId, Io, NodeCore, Out, TopicKind};
use crate::error::NodeError;
use crate::inbox::{Inbox, RateLimited};
use crate::operator::{self, OperatorState, Request};
use crate::plan_collector::{PlanCollector, PlanRefused};
use crate::refusal::Refusal;
use crate::sim::gate::{self, CmdGate, Gated, Gid, NodeWriters, ParticipantInfo};
use crate::sim::{Mode, SimCore};
use crate::time::{earliest, Every, Moment};
use crate::topics;
use coverage_core::layer1::Layer1Plan;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, RegionAssignment, RegionStatus};
use coverage_msgs::crazyflie_interfaces::{FullState, NotifySetpointsStopRequest, NotifySetpointsStopResponse, Status};
use coverage_msgs::diagnostic_msgs::DiagnosticArray;
use coverage_msgs::geometry_msgs::{Point, Pose, PoseArray, PoseStamped, Quaternion, Twist, TwistStamped, Vector3};
use coverage_msgs::sensor_msgs::BatteryState;
use coverage_msgs::std_msgs::Header;
use coverage_msgs::std_srvs::{EmptyRequest, EmptyResponse, SetBool, SetBoolRequest, Trigger};
use coverage_msgs::tf2_msgs::TFMessage;
use std::collections::BTreeMap;
use std::time::Duration;

pub enum BridgeInput {
    Assignment(Box<RegionAssignment>),
    Tf(TFMessage),
    Pose(usize, PoseStamped),
    Cmd(usize, TwistStamped, Gid),
    /// A participant's `ros_discovery_info`: which node owns which writer (the command gate).
    Discovery(ParticipantInfo),
    RegionStatus(usize, RegionStatus),
    ControllerStatus(usize, ControllerStatus),
    /// `/cfK/status` (hardware): the battery voltage.
    Status(usize, Status),
    /// An operator request on its service ([`crate::operator`]).
    Operator(CallId, Request),
}

/// Where the mission is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    WaitingForPlan,
    TakingOff,
    Starting,
    Covering,
    Landing,
    /// Emergency stop: nothing streams; the node ends once the stop request had time to go out.
    Stopped,
    Done,
}

struct Pubs {
    setpoints: Vec<Out<FullState>>,
    poses: Vec<Out<PoseStamped>>,
    all: Out<PoseArray>,
    notify: Vec<ClientId<NotifySetpointsStopRequest>>,
    /// `--battery-status`: each robot's `/robot_N/battery_state` from its `/cfK/status`.
    batteries: Vec<Out<BatteryState>>,
    operator_state: Out<DiagnosticArray>,
    diagnostics: Out<DiagnosticArray>,
    /// Crazyswarm2's `/all/emergency`.
    emergency: ClientId<EmptyRequest>,
}

/// The bridge: the mission's phases around [`Flight`] and [`SimCore`].
pub struct BridgeNode {
    opts: BridgeOptions,
    phase: Phase,
    plans: PlanCollector,
    plan: Option<Layer1Plan>,
    flight: Flight,
    core: Option<SimCore>,
    pubs: Option<Pubs>,
    /// Crazyflie name → robot index (0-based).
    index: BTreeMap<String, usize>,
    /// Commands only from each robot's controller (as swarm_sim's `cmd_from_controller_only`).
    writers: NodeWriters,
    gate: CmdGate,
    deadline: Moment,
    resend: Every,
    setpoint_timer: Every,
    /// Covering: when step 0 went out (sim time of the mission's t = 0).
    cover_t0: Moment,
    warn_close: RateLimited,
    warn_frame: RateLimited,
    warn_start: RateLimited,
    too_close_ticks: u64,
    last_progress: Moment,
    started_at: Option<Moment>,
    /// The time of the latest callback (the flight's length when it ends).
    last_now: Moment,
    operator: OperatorState,
    /// `/diagnostics` at [`DIAGNOSTICS_PERIOD`] once the mission has steps (as swarm_sim's).
    diagnostics: crate::diagnostics::Diagnostics,
    diag_timer: Every,
    failure: Option<String>,
}

/// `/diagnostics` period of the bridge (2 Hz, swarm_sim's default).
const DIAGNOSTICS_PERIOD: Duration = Duration::from_millis(500);

/// After an emergency stop, how long the node stays up so the stop request reaches Crazyswarm2.
const STOP_LINGER: Duration = Duration::from_secs(1);

impl BridgeNode {
    pub fn new(opts: BridgeOptions) -> BridgeNode {
        let names: Vec<String> = opts.crazyflies.iter().map(|c| c.name.clone()).collect();
        let index = names.iter().enumerate().map(|(i, n)| (n.clone(), i)).collect();
        let period = crate::conv::period_from_hz(opts.flight.setpoint_rate_hz);
        BridgeNode {
            flight: Flight::new(opts.flight.clone(), &opts.field, &names),
            phase: Phase::WaitingForPlan,
            plans: PlanCollector::new(opts.expect.clone().map(Into::into)),
            plan: None,
            core: None,
            pubs: None,
            index,
            writers: NodeWriters::default(),
            gate: CmdGate::new(
                (1..=opts.crazyflies.len()).map(topics::controller_node).collect(),
                opts.cmd_from_controller_only,
            ),
            deadline: Moment::ZERO + opts.startup_timeout,
            resend: Every::starting(Moment::ZERO, opts.resend),
            setpoint_timer: Every::starting(Moment::ZERO, period),
            cover_t0: Moment::ZERO,
            warn_close: RateLimited::default(),
            warn_frame: RateLimited::default(),
            warn_start: RateLimited::default(),
            too_close_ticks: 0,
            last_progress: Moment::ZERO,
            started_at: None,
            last_now: Moment::ZERO,
            operator: OperatorState::new(opts.crazyflies.len()),
            diagnostics: Default::default(),
            diag_timer: Every::starting(Moment::ZERO, DIAGNOSTICS_PERIOD),
            failure: None,
            opts,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    pub fn flight(&self) -> &Flight {
        &self.flight
    }

    fn on_assignment(&mut self, a: RegionAssignment, io: &mut Io<'_, BridgeInput>) -> Result<(), Refusal> {
        if self.phase != Phase::WaitingForPlan || self.plan.is_some() {
            return Ok(());
        }
        let plan = match self.plans.take(&a) {
            Ok(Some(plan)) => plan,
            Ok(None) => return Ok(()),
            Err(PlanRefused::Assignment(e)) => return Err(e.into()),
            Err(e @ PlanRefused::NotExpected { .. }) => {
                self.fail(io, e.to_string());
                return Ok(());
            }
        };
        if let Err(e) =
            super::crazyflies::check_against(&self.opts.crazyflies, &plan.bases, plan.start, &self.opts.crazyflies_path)
        {
            self.fail(io, e.to_string());
            return Ok(());
        }
        io.learn_plan(&a);
        log::info!(
            "plan version {}: {} robots in {} regions; waiting for every robot's pose",
            a.plan_version,
            plan.robots(),
            plan.l()
        );
        self.advertise(&plan, io);
        self.plan = Some(plan);
        self.maybe_take_off(io);
        Ok(())
    }

    fn advertise(&mut self, plan: &Layer1Plan, io: &mut Io<'_, BridgeInput>) {
        let n = plan.robots();
        let names: Vec<String> = self.opts.crazyflies.iter().map(|c| c.name.clone()).collect();
        let pubs = Pubs {
            setpoints: names
                .iter()
                .map(|c| io.advertise_like(&topics::cf_cmd_full_state(c), topics::CF_CMD_FULL_STATE, 1))
                .collect(),
            poses: (1..=n).map(|i| io.advertise(&topics::pose(i), 1)).collect(),
            all: io.advertise(topics::POSES, 1),
            notify: names
                .iter()
                .map(|c| {
                    io.client::<NotifySetpointsStopRequest, NotifySetpointsStopResponse>(
                        &topics::cf_notify_setpoints_stop(c),
                        "crazyflie_interfaces",
                        "NotifySetpointsStop",
                    )
                })
                .collect(),
            operator_state: io.advertise(operator::STATE_TOPIC, 1),
            diagnostics: io.advertise(topics::DIAGNOSTICS, 1),
            emergency: io.client::<EmptyRequest, EmptyResponse>(topics::CF_ALL_EMERGENCY, "std_srvs", "Empty"),
            batteries: if self.opts.battery_status {
                (1..=n).map(|i| io.advertise(&topics::battery_state(i), plan.l())).collect()
            } else {
                Vec::new()
            },
        };
        if self.opts.battery_status {
            for (i, cf) in self.opts.crazyflies.iter().enumerate() {
                io.subscribe_like(&topics::cf_status(&cf.name), topics::CF_STATUS, 1, Check::Validate, move |m| {
                    BridgeInput::Status(i, m)
                });
            }
        }
        // Every participant's newest announcement must survive the others' start-up bursts.
        let gate_depth = gate::discovery_info_depth(n + plan.l() + 8);
        io.subscribe_with_writer(topics::ROS_DISCOVERY_INFO, gate_depth, TopicKind::Dds, Check::DecodeOnly, |m, _| {
            BridgeInput::Discovery(m)
        });
        if !self.opts.cmd_from_controller_only {
            log::warn!("cmd_from_controller_only is false: any writer on this domain can command the robots");
        }
        for i in 0..n {
            io.subscribe_with_writer(&topics::cmd_vel(i + 1), 1, TopicKind::Ros, Check::DecodeOnly, move |m, w| {
                BridgeInput::Cmd(i, m, w)
            });
            io.subscribe(&topics::controller_status(i + 1), 1, Check::Validate, move |m| {
                BridgeInput::ControllerStatus(i, m)
            });
        }
        for j in 0..plan.l() {
            io.subscribe(&topics::region_status(j + 1), 1, Check::Validate, move |m| BridgeInput::RegionStatus(j, m));
        }
        io.serve::<Trigger>(operator::EMERGENCY_STOP, |c, _| BridgeInput::Operator(c, Request::EmergencyStop));
        io.serve::<Trigger>(operator::LAND, |c, _| BridgeInput::Operator(c, Request::Land));
        io.serve::<SetBool>(operator::PAUSE, |c, r: SetBoolRequest| BridgeInput::Operator(c, Request::Pause(r.data)));
        for i in 1..=n {
            io.serve::<Trigger>(&operator::go_home(i), move |c, _| BridgeInput::Operator(c, Request::GoHome(i)));
        }
        self.flight.home_speed_mps = plan.control.cbf.max_speed_mps;
        io.publish(pubs.operator_state, self.operator.to_msg(io.stamp()));
        self.pubs = Some(pubs);
    }

    /// An operator request: the state changes, the reply says what was done, the robots act:
    /// emergency stop → Crazyswarm2's `/all/emergency` and no more setpoints; land → every robot
    /// flies to its pad and lands there; go home → that robot alone; pause → every robot flying
    /// hovers until resumed.
    fn on_operator(&mut self, call: CallId, req: Request, io: &mut Io<'_, BridgeInput>) {
        let reply = self.operator.apply(req);
        let service = req.service();
        let now = io.now();
        if reply.changed {
            log::warn!("{service}: {}; {}", reply.message, self.operator.describe());
            if let Some(p) = &self.pubs {
                io.publish(p.operator_state, self.operator.to_msg(io.stamp()));
            }
            match req {
                Request::EmergencyStop => {
                    self.flight.stop_all();
                    if let Some(p) = &self.pubs {
                        io.call(p.emergency, EmptyRequest::default());
                    }
                    log::error!("emergency stop: {} called, no more setpoints", topics::CF_ALL_EMERGENCY);
                    self.failure = Some("emergency stop".into());
                    self.phase = Phase::Stopped;
                    self.deadline = now + STOP_LINGER;
                }
                Request::Land => {
                    for i in 0..self.flight.n() {
                        if let Some(e) = self.flight.go_home(i) {
                            log_event(&e, &self.opts.crazyflies);
                        }
                    }
                    self.failure = Some("landed by the operator".into());
                    self.land(io, "the operator's land");
                }
                Request::GoHome(n) => {
                    if let Some(e) = self.flight.go_home(n - 1) {
                        log_event(&e, &self.opts.crazyflies);
                    }
                }
                Request::Pause(true) => {
                    for i in 0..self.flight.n() {
                        if let Some(e) = self.flight.hover(i, super::flight::HoverReason::Operator, now) {
                            log_event(&e, &self.opts.crazyflies);
                        }
                    }
                }
                Request::Pause(false) => {
                    for i in 0..self.flight.n() {
                        if let Some(e) = self.flight.resume(i) {
                            log_event(&e, &self.opts.crazyflies);
                        }
                    }
                }
            }
        } else {
            log::info!("{service}: {} (success: {})", reply.message, reply.success);
        }
        match req {
            Request::Pause(_) => io.respond::<SetBool>(call, reply.set_bool()),
            _ => io.respond::<Trigger>(call, reply.trigger()),
        };
    }

    fn fail(&mut self, io: &mut Io<'_, BridgeInput>, why: String) {
        log::error!("{why}");
        self.failure = Some(why.clone());
        io.fail(NodeError::Run(why));
    }

    /// With the plan and every pose: the climb starts.
    fn maybe_take_off(&mut self, io: &mut Io<'_, BridgeInput>) {
        if self.phase != Phase::WaitingForPlan || self.plan.is_none() || !self.flight.has_every_pose() {
            return;
        }
        let now = io.now();
        for (i, cf) in self.opts.crazyflies.iter().enumerate() {
            let p = self.flight.pose(i).unwrap_or_default();
            let b = P3::new(cf.initial_position[0], cf.initial_position[1], cf.initial_position[2]);
            let d = ((p.x - b.x).powi(2) + (p.y - b.y).powi(2)).sqrt();
            if d > super::crazyflies::BASE_TOLERANCE_M * 4.0 {
                log::warn!(
                    "robot {} ({}): measured at ({:.3}, {:.3}), {d:.3} m from its initial_position: it takes off \
                     from where it is",
                    i + 1,
                    cf.name,
                    p.x,
                    p.y
                );
            }
        }
        self.flight.take_off(now);
        self.phase = Phase::TakingOff;
        self.started_at = Some(now);
        self.setpoint_timer = Every::now(now, self.setpoint_timer.period);
        log::info!(
            "take-off: {} robots to {} (climb {} s)",
            self.flight.n(),
            (0..self.flight.n())
                .map(|i| format!("{:.2} m", self.opts.flight.altitude_of(i)))
                .collect::<Vec<_>>()
                .join(", "),
            self.opts.flight.takeoff_duration_s
        );
    }

    /// Every robot's flight is settled: step 0 goes out.
    fn start_mission(&mut self, io: &mut Io<'_, BridgeInput>) {
        let now = io.now();
        let Some(plan) = self.plan.clone() else { return };
        let mut core = match SimCore::new(Mode::Realtime, plan, self.opts.duration_s, false, false, now) {
            Ok(c) => c,
            Err(e) => return self.fail(io, e.to_string()),
        };
        core.out.record.engine = "crazyswarm2".into();
        let measured: Vec<_> = (0..self.flight.n()).map(|i| self.flight.pose(i).unwrap_or_default().xy()).collect();
        core.place(&measured, now);
        self.core = Some(core);
        self.phase = Phase::Starting;
        self.deadline = now + self.opts.startup_timeout;
        self.resend = Every::starting(now, self.opts.resend);
        self.publish_step(io);
        log::info!("every robot settled: step 0 published, waiting for every controller's answer");
    }

    fn publish_step(&self, io: &mut Io<'_, BridgeInput>) {
        let (Some(c), Some(p)) = (&self.core, &self.pubs) else { return };
        let stamp = c.clock.stamp(c.k);
        io.publish(p.all, pose_array(&c.pos, stamp));
        for (&o, x) in p.poses.iter().zip(&c.pos) {
            io.publish(o, pose_stamped(*x, stamp));
        }
    }

    fn command(&self, i: usize, now: Moment) -> Command {
        let Some(c) = &self.core else { return Command::NotYet };
        match c.latest_command(i, self.opts.cmd_timeout, now) {
            Some(u) => Command::Fresh(u),
            None if c.missing().0.contains(&(i + 1)) => Command::NotYet,
            None => Command::Stale,
        }
    }

    /// One setpoint tick: the flight's monitors and every robot's setpoint.
    fn on_setpoint_tick(&mut self, io: &mut Io<'_, BridgeInput>) {
        let now = io.now();
        if matches!(self.phase, Phase::TakingOff | Phase::Starting | Phase::Covering)
            && self.opts.land_request.load(std::sync::atomic::Ordering::SeqCst)
        {
            self.failure = Some("landed on a shutdown signal".into());
            self.land(io, "shutdown signal");
        }
        let covering = self.phase == Phase::Covering;
        let cmds: Vec<Command> = (0..self.flight.n()).map(|i| self.command(i, now)).collect();
        let (sps, events) = self.flight.tick(now, covering, |i| cmds[i]);
        let mut out_changed = false;
        for e in events {
            log_event(&e, &self.opts.crazyflies);
            // A robot landing before the mission's end leaves it: the allocator re-plans
            // without it (with adaptive.reallocation).
            if let FlightEvent::Landing { robot, why } = e {
                if why != "mission end" && why != "home" {
                    out_changed |= self.operator.take_out(robot);
                }
            }
        }
        if out_changed {
            log::warn!("{}", self.operator.describe());
            if let Some(p) = &self.pubs {
                io.publish(p.operator_state, self.operator.to_msg(io.stamp()));
            }
        }
        if let Some(p) = &self.pubs {
            let stamp = io.stamp();
            for (i, sp) in sps.iter().enumerate() {
                if let Some(sp) = sp {
                    io.publish(p.setpoints[i], full_state(sp, stamp));
                }
            }
        }
        let d = self.opts.collision_distance_m;
        let close = self.flight.pairs_closer_than(d);
        if !close.is_empty() {
            self.too_close_ticks += 1;
            if let Some(line) = self
                .warn_close
                .warn(now, || format!("safety: robots closer than D = {d} m in 3-D (robot, robot, m): {close:?}"))
            {
                log::error!("{line}");
            }
        }
        if self.phase == Phase::Covering && (0..self.flight.n()).all(|i| !self.flight.in_mission(i)) {
            // (Robots flying home keep flying home: land_all leaves them be.)
            self.failure = Some("every robot left the mission (see the warnings above)".into());
            self.land(io, "no robot is left in the mission");
        }
        match self.phase {
            Phase::TakingOff if self.flight.climbs_done() => self.start_mission(io),
            Phase::Landing if self.flight.all_landed() => self.finish_flight(io),
            _ => {}
        }
    }

    fn finish_flight(&mut self, io: &mut Io<'_, BridgeInput>) {
        if let Some(p) = &self.pubs {
            for &c in &p.notify {
                io.call(c, NotifySetpointsStopRequest { group_mask: 0, remain_valid_millisecs: 100 });
            }
        }
        log::info!("every robot landed: setpoint streams stopped (notify_setpoints_stop)");
        self.phase = Phase::Done;
        io.stop();
    }

    fn land(&mut self, io: &mut Io<'_, BridgeInput>, why: &str) {
        let now = io.now();
        log::info!("landing every robot: {why}");
        for e in self.flight.land_all(now) {
            log_event(&e, &self.opts.crazyflies);
        }
        self.phase = Phase::Landing;
        // Homing robots first fly to their pads: the field's diagonal at the homing speed.
        let f = &self.opts.field;
        let home_s = (f.max - f.min).norm() / self.flight.home_speed_mps.max(1e-3);
        self.deadline = now + Duration::from_secs_f64(self.opts.flight.land_duration_s + home_s + 10.0);
    }

    /// A step is due (covering).
    fn on_step_due(&mut self, io: &mut Io<'_, BridgeInput>) {
        let now = io.now();
        let measured: Vec<_> = (0..self.flight.n()).map(|i| self.flight.pose(i).unwrap_or_default().xy()).collect();
        let Some(core) = self.core.as_mut() else { return };
        if !core.record_step() {
            self.land(io, "the mission's duration is reached");
            return;
        }
        core.advance_measured(&measured, self.opts.cmd_timeout, now);
        if self.opts.progress && now.saturating_duration_since(self.last_progress) >= Duration::from_secs(1) {
            self.last_progress = now;
            let t = core.k as f64 * core.plan.dt_s;
            io.progress(format!("t = {t:7.2} s  ζ = {:.4}", coverage_core::world::zeta(&core.zeta_parts).0));
        }
        self.publish_step(io);
    }

    fn next_step_at(&self) -> Option<Moment> {
        let c = self.core.as_ref()?;
        (self.phase == Phase::Covering)
            .then(|| self.cover_t0 + Duration::from_nanos((c.k + 1) * c.clock.dt_ns.max(1) as u64))
    }

    fn on_pose(&mut self, i: usize, p: &Pose, io: &mut Io<'_, BridgeInput>) {
        let q = &p.position;
        if !(q.x.is_finite() && q.y.is_finite() && q.z.is_finite()) {
            return;
        }
        self.flight.on_pose(i, P3::new(q.x, q.y, q.z), io.now());
        if self.phase == Phase::WaitingForPlan {
            self.maybe_take_off(io);
        }
    }
}

impl BridgeNode {
    /// Commands through the gate: to the mission, or refused on the robot's topic.
    fn on_cmds(&mut self, gated: Vec<Gated>, io: &mut Io<'_, BridgeInput>) {
        let now = io.now();
        for g in gated {
            let (i, r) = g.into_result();
            let r = match (r, self.core.as_mut()) {
                (Ok(m), Some(c)) => c.on_cmd(i, &m, now),
                (Ok(_), None) => Ok(()),
                (Err(e), _) => Err(e),
            };
            if let Err(e) = r {
                io.drop(&topics::cmd_vel(i + 1), &e);
            }
        }
        if self.phase == Phase::Starting && self.core.as_ref().is_some_and(|c| c.all_commanded()) {
            self.phase = Phase::Covering;
            self.cover_t0 = now;
            log::info!("every robot answered step 0: covering for {} s", self.opts.duration_s);
        }
    }

    /// `/diagnostics`: the mission's health as swarm_sim reports it (mode `crazyswarm2`).
    fn publish_diagnostics(&mut self, io: &mut Io<'_, BridgeInput>) {
        let (Some(c), Some(p)) = (&self.core, &self.pubs) else { return };
        let mut h = c.health("crazyswarm2", self.opts.cmd_timeout, io.now(), io.dropped(None));
        h.foreign_cmds = io.dropped(Some(crate::inbox::DropKind::ForeignWriter));
        io.publish(p.diagnostics, self.diagnostics.build(&h, c.clock.stamp(c.k)));
    }

    /// A Crazyflie's status: its voltage to the battery monitor and, once the mission has steps,
    /// as `/robot_N/battery_state` (the share of the range from the critical voltage to a full
    /// cell, [`FULL_CELL_V`]: a rough estimate the controllers' return rule can act on).
    fn on_status(&mut self, i: usize, m: &Status, io: &mut Io<'_, BridgeInput>) {
        let Some(cf) = self.opts.crazyflies.get(i) else { return };
        let v = f64::from(m.battery_voltage);
        let crit = cf.voltage_critical_v;
        self.flight.on_voltage(i, v, crit, io.now());
        let (Some(c), Some(p)) = (&self.core, &self.pubs) else { return };
        let Some(&out) = p.batteries.get(i) else { return };
        let pct = ((v - crit) / (FULL_CELL_V - crit)).clamp(0.0, 1.0) as f32;
        io.publish(
            out,
            BatteryState {
                header: Header { stamp: c.clock.stamp(c.k), frame_id: format!("robot_{}", i + 1) },
                voltage: m.battery_voltage,
                temperature: f32::NAN,
                current: f32::NAN,
                charge: f32::NAN,
                capacity: f32::NAN,
                design_capacity: f32::NAN,
                percentage: pct,
                power_supply_status: BatteryState::POWER_SUPPLY_STATUS_DISCHARGING,
                power_supply_health: BatteryState::POWER_SUPPLY_HEALTH_GOOD,
                power_supply_technology: BatteryState::POWER_SUPPLY_TECHNOLOGY_LIPO,
                present: true,
                cell_voltage: vec![m.battery_voltage],
                cell_temperature: Vec::new(),
                location: cf.name.clone(),
                serial_number: String::new(),
            },
        );
    }
}

/// A full LiPo cell, V.
pub const FULL_CELL_V: f64 = 4.2;

fn log_event(e: &FlightEvent, cfs: &[super::crazyflies::Crazyflie]) {
    let name = |r: usize| cfs.get(r - 1).map_or("?", |c| c.name.as_str());
    match e {
        FlightEvent::AtAltitude { robot, z } => {
            log::info!("robot {robot} ({}): at altitude, z = {z:.3} m", name(*robot))
        }
        FlightEvent::LeftOut { robot, z, want } => log::error!(
            "robot {robot} ({}): z = {z:.3} m, not within the tolerance of its altitude {want:.2} m: left out, landing",
            name(*robot)
        ),
        FlightEvent::Hover { robot, why } => log::warn!("robot {robot} ({}): hovering: {}", name(*robot), why.as_str()),
        FlightEvent::Resumed { robot } => {
            log::info!("robot {robot} ({}): fresh commands again: flying on", name(*robot))
        }
        FlightEvent::Landing { robot, why } => log::warn!("robot {robot} ({}): landing: {why}", name(*robot)),
        FlightEvent::Landed { robot, z } => log::info!("robot {robot} ({}): landed, z = {z:.3} m", name(*robot)),
        FlightEvent::Homing { robot } => log::warn!("robot {robot} ({}): flying home to land", name(*robot)),
    }
}

/// A setpoint as Crazyswarm2's `cmd_full_state` (world frame, fixed yaw).
pub fn full_state(sp: &Setpoint, stamp: coverage_msgs::builtin_interfaces::Time) -> FullState {
    let (s, c) = (sp.yaw_rad / 2.0).sin_cos();
    FullState {
        header: Header { stamp, frame_id: super::WORLD_FRAME.into() },
        pose: Pose {
            position: Point { x: sp.pos.x, y: sp.pos.y, z: sp.pos.z },
            orientation: Quaternion { x: 0.0, y: 0.0, z: s, w: c },
        },
        twist: Twist { linear: Vector3 { x: sp.vel.x, y: sp.vel.y, z: sp.vel.z }, angular: Vector3::default() },
        acc: Vector3::default(),
    }
}

impl NodeCore for BridgeNode {
    type Input = BridgeInput;
    type Refusal = Refusal;
    type Outcome = BridgeOutcome;

    fn start(&mut self, io: &mut Io<'_, BridgeInput>) {
        io.subscribe(topics::ASSIGNMENTS, 64, Check::Validate, |a| BridgeInput::Assignment(Box::new(a)));
        match self.opts.pose_source {
            PoseSource::Tf => {
                io.subscribe(topics::TF, 1, Check::Validate, BridgeInput::Tf);
            }
            PoseSource::Pose => {
                for (i, cf) in self.opts.crazyflies.iter().enumerate() {
                    io.subscribe_like(&topics::cf_pose(&cf.name), topics::CF_POSE, 1, Check::Validate, move |m| {
                        BridgeInput::Pose(i, m)
                    });
                }
            }
        }
        let now = io.now();
        self.deadline = now + self.opts.startup_timeout;
    }

    fn on_input(&mut self, input: BridgeInput, io: &mut Io<'_, BridgeInput>) -> Result<(), Refusal> {
        self.last_now = io.now();
        match input {
            BridgeInput::Assignment(a) => return self.on_assignment(*a, io),
            BridgeInput::Tf(m) => {
                for t in &m.transforms {
                    let Some(&i) = self.index.get(&t.child_frame_id) else { continue };
                    if t.header.frame_id != self.opts.world_frame {
                        let (got, want) = (t.header.frame_id.clone(), self.opts.world_frame.clone());
                        if let Some(l) = self.warn_frame.warn(io.now(), || {
                            format!(
                                "{}: transform of {} in frame '{got}', not '{want}': ignored",
                                topics::TF,
                                t.child_frame_id
                            )
                        }) {
                            log::warn!("{l}");
                        }
                        continue;
                    }
                    let tr = &t.transform.translation;
                    let p = Pose { position: Point { x: tr.x, y: tr.y, z: tr.z }, orientation: Quaternion::default() };
                    self.on_pose(i, &p, io);
                }
            }
            BridgeInput::Pose(i, m) => {
                if m.header.frame_id != self.opts.world_frame {
                    return Err(Refusal::Frame(m.header.frame_id));
                }
                self.on_pose(i, &m.pose, io);
            }
            BridgeInput::Cmd(i, m, w) => {
                let gated = self.gate.on_cmd(i, w, m, &self.writers);
                self.on_cmds(gated, io);
            }
            BridgeInput::Discovery(info) => {
                self.writers.update(&info)?;
                let released = self.gate.release(&self.writers);
                self.on_cmds(released, io);
            }
            BridgeInput::RegionStatus(j, m) => {
                if let Some(c) = self.core.as_mut() {
                    c.on_region_status(j, &m);
                }
            }
            BridgeInput::ControllerStatus(i, m) => {
                if let Some(c) = self.core.as_mut() {
                    c.on_ctl_status(i, m);
                }
            }
            BridgeInput::Status(i, m) => self.on_status(i, &m, io),
            BridgeInput::Operator(call, req) => self.on_operator(call, req, io),
        }
        Ok(())
    }

    fn next_wake(&self) -> Option<Moment> {
        let flying = matches!(self.phase, Phase::TakingOff | Phase::Starting | Phase::Covering | Phase::Landing);
        let deadline = matches!(self.phase, Phase::WaitingForPlan | Phase::Starting | Phase::Landing | Phase::Stopped);
        earliest([
            flying.then(|| self.setpoint_timer.next()),
            deadline.then_some(self.deadline),
            matches!(self.phase, Phase::Starting | Phase::WaitingForPlan).then(|| self.resend.next()),
            self.next_step_at(),
            self.core.as_ref().map(|_| self.diag_timer.next()),
        ])
    }

    fn on_wake(&mut self, io: &mut Io<'_, BridgeInput>) {
        let now = io.now();
        self.last_now = now;
        if self.phase == Phase::WaitingForPlan && self.opts.land_request.load(std::sync::atomic::Ordering::SeqCst) {
            self.failure = Some("stopped on a shutdown signal before the take-off".into());
            self.phase = Phase::Done;
            io.stop();
            return;
        }
        if self.next_step_at().is_some_and(|t| t <= now) {
            self.on_step_due(io);
        }
        if self.core.is_some() && self.diag_timer.fire(now) {
            self.publish_diagnostics(io);
        }
        if matches!(self.phase, Phase::TakingOff | Phase::Starting | Phase::Covering | Phase::Landing)
            && self.setpoint_timer.fire(now)
        {
            self.on_setpoint_tick(io);
        }
        if matches!(self.phase, Phase::Starting | Phase::WaitingForPlan) && self.resend.fire(now) {
            // Step 0 again while the controllers join (waiting for the plan: only a wake-up to
            // see a shutdown request).
            if self.phase == Phase::Starting {
                self.publish_step(io);
                let (robots, _) = self.core.as_ref().map(|c| c.missing()).unwrap_or_default();
                let held = self.gate.holding();
                if let Some(l) = self.warn_start.warn(now, || {
                    format!(
                        "start-up: step 0 re-sent; no answer yet from the controllers of robots {robots:?} (commands \
                         held for a writer not yet announced in ros_discovery_info: robots {held:?})"
                    )
                }) {
                    log::info!("{l}");
                }
            }
        }
        let deadline = matches!(self.phase, Phase::WaitingForPlan | Phase::Starting | Phase::Landing | Phase::Stopped);
        if deadline && now >= self.deadline {
            match self.phase {
                Phase::Stopped => {
                    self.phase = Phase::Done;
                    io.stop();
                }
                Phase::WaitingForPlan => {
                    let why = if self.plan.is_none() {
                        format!(
                            "start-up: no complete set of region assignments on {} within {:?} (is task_allocator \
                             running on this ROS_DOMAIN_ID?)",
                            topics::ASSIGNMENTS,
                            self.opts.startup_timeout
                        )
                    } else {
                        format!(
                            "start-up: no pose of robots {:?} within {:?} (is Crazyswarm2's server running, and \
                             --pose-source {} right?)",
                            self.flight.without_pose(),
                            self.opts.startup_timeout,
                            self.opts.pose_source.as_str()
                        )
                    };
                    self.fail(io, why);
                }
                Phase::Starting => {
                    let (robots, _) = self.core.as_ref().map(|c| c.missing()).unwrap_or_default();
                    log::error!(
                        "start-up: no answer to step 0 within {:?} from the controllers of robots {robots:?}: landing",
                        self.opts.startup_timeout
                    );
                    self.failure = Some(format!("no answer to step 0 from robots {robots:?}"));
                    self.land(io, "start-up failed");
                }
                Phase::Landing => {
                    log::error!("landing: not every robot reported down within the landing deadline");
                    self.failure = Some("landing deadline".into());
                    self.finish_flight(io);
                }
                _ => {}
            }
        }
    }

    fn finish(self, inbox: &Inbox) -> BridgeOutcome {
        // From the take-off to the last callback, on the node's clock (sim time in simulation).
        let wall = self.started_at.map_or(Duration::ZERO, |t| self.last_now.saturating_duration_since(t));
        BridgeOutcome {
            sim: self.core.map(|c| c.finish(wall)),
            robots: self.flight.reports(),
            min_distance_3d_m: self.flight.min_distance_3d_m,
            too_close_ticks: self.too_close_ticks,
            dropped: inbox.dropped(),
            failure: self.failure,
            completed: self.phase == Phase::Done,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assignment::assignment_messages;
    use crate::bridge::crazyflies::Crazyflie;
    use crate::conv::twist_stamped;
    use crate::driver::testing::Harness;
    use coverage_core::geom::v2;
    use coverage_msgs::builtin_interfaces::Time;
    use coverage_msgs::geometry_msgs::{Transform, TransformStamped};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    fn at(s: f64) -> Moment {
        Moment::ZERO + Duration::from_secs_f64(s)
    }

    fn options(plan: &Layer1Plan) -> BridgeOptions {
        let (cfg, _, _) = crate::test_support::arena();
        BridgeOptions {
            crazyflies: plan
                .bases
                .iter()
                .enumerate()
                .map(|(i, b)| Crazyflie {
                    name: format!("cf{}", i + 1),
                    initial_position: [b.x, b.y, 0.0],
                    voltage_critical_v: 3.7,
                })
                .collect(),
            crazyflies_path: "crazyflies.yaml".into(),
            flight: cfg.flight.clone().unwrap(),
            field: cfg.field(),
            collision_distance_m: cfg.control.cbf.collision_distance_m,
            duration_s: 1.0,
            pose_source: PoseSource::Tf,
            battery_status: false,
            world_frame: "world".into(),
            cmd_timeout: Duration::from_millis(500),
            startup_timeout: Duration::from_secs(10),
            cmd_from_controller_only: false,
            resend: Duration::from_millis(250),
            progress: false,
            expect: Some(("arena".into(), plan.l(), 0)),
            record: None,
            report: None,
            land_request: Arc::new(AtomicBool::new(false)),
            ros: Default::default(),
        }
    }

    fn tf(ps: &[(usize, f64, f64, f64)], frame: &str) -> BridgeInput {
        BridgeInput::Tf(TFMessage {
            transforms: ps
                .iter()
                .map(|&(i, x, y, z)| TransformStamped {
                    header: Header { stamp: Time::ZERO, frame_id: frame.into() },
                    child_frame_id: format!("cf{}", i + 1),
                    transform: Transform { translation: Vector3 { x, y, z }, rotation: Quaternion::default() },
                })
                .collect(),
        })
    }

    /// Every robot measured at its base at height `z`, at `now`.
    fn poses_at(h: &mut Harness<BridgeNode>, plan: &Layer1Plan, z: f64, now: Moment) {
        let ps: Vec<_> = plan.bases.iter().enumerate().map(|(i, b)| (i, b.x, b.y, z)).collect();
        h.input(tf(&ps, "world"), now).unwrap();
    }

    fn planned(opts: BridgeOptions, plan: &Layer1Plan) -> Harness<BridgeNode> {
        let mut h = Harness::start(BridgeNode::new(opts), Moment::ZERO);
        for a in assignment_messages(plan, Time::ZERO) {
            h.input(BridgeInput::Assignment(Box::new(a)), Moment::ZERO).unwrap();
        }
        h
    }

    #[test]
    fn takes_off_once_it_has_the_plan_and_every_pose_then_covers_on_the_step_grid_and_lands() {
        let (_, _, plan) = crate::test_support::arena();
        let n = plan.robots();
        let mut h = planned(options(&plan), &plan);
        assert_eq!(h.core.phase(), Phase::WaitingForPlan, "no pose yet");
        assert!(h.io.advertised("/cf1/cmd_full_state") && h.io.subscribed("/robot_3/cmd_vel"));
        // A transform in another frame is no pose.
        let ps: Vec<_> = plan.bases.iter().enumerate().map(|(i, b)| (i, b.x, b.y, 0.0)).collect();
        h.input(tf(&ps, "odom"), at(0.1)).unwrap();
        assert_eq!(h.core.phase(), Phase::WaitingForPlan);
        poses_at(&mut h, &plan, 0.0, at(0.2));
        assert_eq!(h.core.phase(), Phase::TakingOff);
        // The climb: setpoints at 50 Hz, each robot to its layer.
        let mut t = 0.2;
        while t < 2.8 {
            t += 0.02;
            poses_at(&mut h, &plan, 0.0, at(t));
            h.run_until(at(t));
        }
        let sps = h.io.take::<FullState>("/cf3/cmd_full_state");
        assert!(sps.len() >= 125, "{} setpoints in 2.6 s", sps.len());
        assert!((sps.last().unwrap().pose.position.z - 1.0).abs() < 1e-9, "robot 3 climbs to 1.0 m");
        // At altitude (within the tolerance): step 0 goes out with the measured positions.
        for (i, z) in [(0usize, 0.46), (1, 0.71), (2, 0.95)] {
            let b = plan.bases[i];
            h.input(tf(&[(i, b.x, b.y, z)], "world"), at(t)).unwrap();
        }
        t += 0.02;
        h.run_until(at(t));
        assert_eq!(h.core.phase(), Phase::Starting);
        let p0 = h.io.take::<PoseArray>(topics::POSES);
        assert_eq!(p0.last().unwrap().header.stamp, Time::ZERO);
        // Every controller answers step 0: covering; steps every dt (0.05 s) stamped k·dt.
        let cover_t0 = at(t);
        for i in 0..n {
            h.input(BridgeInput::Cmd(i, twist_stamped(v2(0.1, 0.0), Time::ZERO), Gid::default()), cover_t0).unwrap();
        }
        assert_eq!(h.core.phase(), Phase::Covering);
        for (i, z) in [(0usize, 0.46), (1, 0.71), (2, 0.95)] {
            let b = plan.bases[i];
            h.input(tf(&[(i, b.x, b.y, z)], "world"), cover_t0 + Duration::from_millis(40)).unwrap();
        }
        h.run_until(cover_t0 + Duration::from_millis(60));
        let steps = h.io.take::<PoseArray>(topics::POSES);
        assert_eq!(steps.len(), 1, "step 1 at t0 + 50 ms");
        assert_eq!(steps[0].header.stamp, Time::from_nanos(50_000_000));
        h.run_until(cover_t0 + Duration::from_millis(600));
        let d = h.io.take::<DiagnosticArray>(topics::DIAGNOSTICS);
        assert!(!d.is_empty() && d[0].status[0].values.iter().any(|kv| kv.value == "crazyswarm2"), "{:?}", d.first());
        // The commands move the references (velocity feed-forward 0.1 m/s in x).
        let sp = h.io.take::<FullState>("/cf1/cmd_full_state");
        assert!(sp.iter().any(|s| (s.twist.linear.x - 0.1).abs() < 1e-12), "{:?}", sp.last());
    }

    #[test]
    fn a_plan_for_other_bases_than_crazyflies_yaml_fails_the_start() {
        let (_, _, plan) = crate::test_support::arena();
        let mut o = options(&plan);
        o.crazyflies[1].initial_position[0] += 0.3;
        let mut h = planned(o, &plan);
        let e = format!("{:?}", h.io.stopped);
        assert!(e.contains("robots.cf2.initial_position") && e.contains("robot 2's base"), "{e}");
        assert!(!h.io.advertised("/cf1/cmd_full_state"), "nothing flies");
        poses_at(&mut h, &plan, 0.0, at(0.1));
        assert_eq!(h.core.phase(), Phase::WaitingForPlan);
    }

    #[test]
    fn a_missing_pose_fails_the_start_naming_the_robots() {
        let (_, _, plan) = crate::test_support::arena();
        let mut h = planned(options(&plan), &plan);
        let b = plan.bases[0];
        h.input(tf(&[(0, b.x, b.y, 0.0)], "world"), at(0.1)).unwrap();
        h.run_until(at(11.0));
        let e = format!("{:?}", h.io.stopped);
        assert!(e.contains("no pose of robots [2, 3]"), "{e}");
    }

    #[test]
    fn a_shutdown_request_lands_every_robot_and_then_stops_the_streams() {
        let (_, _, plan) = crate::test_support::arena();
        let o = options(&plan);
        let flag = o.land_request.clone();
        let mut h = planned(o, &plan);
        poses_at(&mut h, &plan, 0.0, at(0.0));
        let mut t = 0.0;
        while t < 1.0 {
            t += 0.02;
            poses_at(&mut h, &plan, 0.2, at(t));
            h.run_until(at(t));
        }
        flag.store(true, std::sync::atomic::Ordering::SeqCst);
        while t < 5.0 && h.io.stopped.is_none() {
            t += 0.02;
            poses_at(&mut h, &plan, 0.0, at(t));
            h.run_until(at(t));
        }
        assert!(matches!(h.io.stopped, Some(Ok(()))), "{:?}", h.io.stopped);
        assert_eq!(h.core.phase(), Phase::Done);
        let last = h.io.take::<FullState>("/cf2/cmd_full_state");
        assert!(last.last().unwrap().pose.position.z.abs() < 1e-3, "descended to the ground: {:?}", last.last());
        assert_eq!(
            h.io.calls,
            ["/cf1/notify_setpoints_stop", "/cf2/notify_setpoints_stop", "/cf3/notify_setpoints_stop"]
        );
        let out = h.finish();
        assert_eq!(out.failure.as_deref(), Some("landed on a shutdown signal"));
    }

    /// Through the take-off to covering (every robot at its layer, every controller answered
    /// step 0); the time it covers from.
    fn covering(h: &mut Harness<BridgeNode>, plan: &Layer1Plan) -> f64 {
        poses_at(h, plan, 0.0, at(0.0));
        let mut t: f64 = 0.0;
        while h.core.phase() == Phase::TakingOff && t < 10.0 {
            t += 0.02;
            for (i, b) in plan.bases.iter().enumerate() {
                let z = (t / 2.5f64).min(1.0) * h.core.opts.flight.altitude_of(i);
                h.input(tf(&[(i, b.x, b.y, z)], "world"), at(t)).unwrap();
            }
            h.run_until(at(t));
        }
        assert_eq!(h.core.phase(), Phase::Starting);
        for i in 0..plan.robots() {
            h.input(BridgeInput::Cmd(i, twist_stamped(v2(0.1, 0.0), Time::ZERO), Gid::default()), at(t)).unwrap();
        }
        assert_eq!(h.core.phase(), Phase::Covering);
        t
    }

    /// Keeps every robot's pose fresh at its layer, every controller commanding 0.1 m/s east for
    /// the latest step, and wakes the node every 20 ms until `until`.
    fn fly(h: &mut Harness<BridgeNode>, plan: &Layer1Plan, from: f64, until: f64) -> f64 {
        let mut t = from;
        while t < until && h.io.stopped.is_none() {
            t += 0.02;
            for (i, b) in plan.bases.iter().enumerate() {
                let z = h.core.opts.flight.altitude_of(i);
                h.input(tf(&[(i, b.x, b.y, z)], "world"), at(t)).unwrap();
            }
            if let Some(k) = h.core.core.as_ref().map(|c| c.clock.stamp(c.k)) {
                for i in 0..plan.robots() {
                    let _ = h.input(BridgeInput::Cmd(i, twist_stamped(v2(0.1, 0.0), k), Gid::default()), at(t));
                }
            }
            h.run_until(at(t));
        }
        t
    }

    #[test]
    fn an_emergency_stop_calls_all_emergency_stops_every_stream_and_ends_the_node() {
        let (_, _, plan) = crate::test_support::arena();
        let mut h = planned(options(&plan), &plan);
        assert!(h.io.serves(operator::EMERGENCY_STOP) && h.io.serves(&operator::go_home(3)));
        let t = covering(&mut h, &plan);
        let t = fly(&mut h, &plan, t, t + 0.5);
        let r = h.call::<Trigger>(operator::EMERGENCY_STOP, Default::default(), at(t)).unwrap().unwrap();
        assert!(r.success, "{r:?}");
        assert_eq!(h.io.calls, [topics::CF_ALL_EMERGENCY]);
        h.io.take::<FullState>("/cf1/cmd_full_state");
        fly(&mut h, &plan, t, t + 0.5);
        assert!(h.io.take::<FullState>("/cf1/cmd_full_state").is_empty(), "no setpoint after the stop");
        fly(&mut h, &plan, t + 0.5, t + 2.0);
        assert!(matches!(h.io.stopped, Some(Ok(()))), "ends STOP_LINGER later: {:?}", h.io.stopped);
        let state = h.io.take::<DiagnosticArray>(operator::STATE_TOPIC);
        assert!(state.last().unwrap().status[0].message.contains("emergency"), "{:?}", state.last());
        assert_eq!(h.finish().failure.as_deref(), Some("emergency stop"));
    }

    #[test]
    fn a_pause_hovers_every_robot_until_resumed_and_land_flies_each_to_its_pad() {
        let (_, _, plan) = crate::test_support::arena();
        let mut h = planned(BridgeOptions { duration_s: 60.0, ..options(&plan) }, &plan);
        let t = covering(&mut h, &plan);
        let t = fly(&mut h, &plan, t, t + 0.3);
        let r = h.call::<SetBool>(operator::PAUSE, SetBoolRequest { data: true }, at(t)).unwrap().unwrap();
        assert!(r.success);
        h.io.take::<FullState>("/cf2/cmd_full_state");
        let t = fly(&mut h, &plan, t, t + 3.0);
        let held = h.io.take::<FullState>("/cf2/cmd_full_state");
        assert!(held.iter().all(|s| s.twist.linear.x == 0.0), "held still, never landed, for 3 s");
        assert_eq!(h.core.phase(), Phase::Covering);
        h.call::<SetBool>(operator::PAUSE, SetBoolRequest { data: false }, at(t)).unwrap().unwrap();
        let t = fly(&mut h, &plan, t, t + 0.2);
        assert!(h.io.take::<FullState>("/cf2/cmd_full_state").iter().any(|s| s.twist.linear.x > 0.0), "flies on");
        // Land: every robot back over its pad at its altitude, then down, then the streams stop.
        assert!(h.call::<Trigger>(operator::LAND, Default::default(), at(t)).unwrap().unwrap().success);
        let t = fly(&mut h, &plan, t, t + 30.0);
        assert!(matches!(h.io.stopped, Some(Ok(()))), "{:?} at {t}", h.io.stopped);
        let last = h.io.take::<FullState>("/cf2/cmd_full_state");
        let p = last.last().unwrap().pose.position;
        let b = plan.bases[1];
        assert!((p.x - b.x).abs() <= 0.05 + 1e-9 && (p.y - b.y).abs() <= 0.05 + 1e-9 && p.z < 1e-3, "{p:?}");
        assert_eq!(h.io.calls.len(), 3, "notify_setpoints_stop per robot: {:?}", h.io.calls);
    }

    #[test]
    fn a_robot_landed_by_a_monitor_is_listed_out_of_service_on_the_state_topic() {
        let (_, _, plan) = crate::test_support::arena();
        let mut h = planned(BridgeOptions { duration_s: 60.0, ..options(&plan) }, &plan);
        let mut t = covering(&mut h, &plan);
        h.io.take::<DiagnosticArray>(operator::STATE_TOPIC);
        // Robot 1's poses stop: it hovers, lands after hover_before_land_s, and is out.
        while t < 5.0 + 2.0 {
            t += 0.02;
            for (i, b) in plan.bases.iter().enumerate().skip(1) {
                let z = h.core.opts.flight.altitude_of(i);
                h.input(tf(&[(i, b.x, b.y, z)], "world"), at(t)).unwrap();
            }
            let k = h.core.core.as_ref().map(|c| c.clock.stamp(c.k)).unwrap();
            for i in 0..plan.robots() {
                let _ = h.input(BridgeInput::Cmd(i, twist_stamped(v2(0.0, 0.0), k), Gid::default()), at(t));
            }
            h.run_until(at(t));
        }
        let st = h.io.take::<DiagnosticArray>(operator::STATE_TOPIC);
        let last = st.last().expect("the state changed");
        assert_eq!(operator::leaving_of_msg(last, 3).unwrap(), std::collections::BTreeSet::from([1]), "{last:?}");
        assert_eq!(h.core.phase(), Phase::Covering, "the others cover on");
    }
}
