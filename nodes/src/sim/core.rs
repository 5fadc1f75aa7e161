//! The simulator's logic without I/O: commands and statuses in, steps, poses and the run record
//! out; wall time is passed in.
//!
//! Lockstep: step k is complete once every robot's command stamped k and (at the record-interval
//! steps) every region's status of step k are in. A missing answer is never substituted: the
//! step is re-requested (its poses re-sent, answered from the nodes' caches) every `resend` until
//! it comes; past the command timeout the missing ones are counted and warned about; past the
//! lockstep timeout the run fails with a message naming the nodes that did not answer
//! ([`SimCore::lockstep_wait`]). Real time: a step is taken at each tick with the latest command
//! per robot (zero once older than the command timeout). Either way the step is p ← p + u·dt in id order through [`integrate`], the kinematics
//! the headless `World` uses, then the safety checks (a pair closer than D, a robot outside the
//! field: counted, warned, reported).
//!
//! Commands: a step the simulator has not published yet is refused (counted, warned); a
//! non-finite one is dropped and the robot commands zero; one beyond the actuator box is clamped
//! (counted); in real time a zero command for the step last applied is a hold that supersedes the
//! robot's previous command (a controller whose inputs went stale stops its robot at once).
//!
//! The operator state ([`SimCore::operator`], [`crate::operator`]) overrides the commands of the
//! robots it concerns at every integration: zero (paused, emergency-stopped), or the way back to
//! the base (landing, sent home: proportional, at most the actuator limit, zero within 5 cm).

use super::Mode;
use crate::conv::{velocity, StepClock};
use crate::diagnostics::{RobotHealth, SwarmHealth};
use crate::inbox::RateLimited;
use crate::operator::{home_command, Action, OperatorState, HOME_GAIN_PER_S};
use crate::refusal::Refusal;
use crate::time::Moment;
use coverage_core::cbf::CbfStats;
use coverage_core::experiment::Recorder;
use coverage_core::geom::{v2, Vec2};
use coverage_core::layer1::Layer1Plan;
use coverage_core::record::RunRecord;
use coverage_core::steps::StepPlan;
use coverage_core::world::{integrate, min_pairwise_distance, zeta};
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, RegionStatus};
use coverage_msgs::geometry_msgs::TwistStamped;
use std::time::Duration;

/// What a run produced.
#[derive(Clone, Debug)]
pub struct SimOutcome {
    pub record: RunRecord,
    /// Steps integrated.
    pub steps: u64,
    /// Raw positions after each step 0..=steps (when kept).
    pub trajectory: Vec<Vec<Vec2>>,
    pub cmd_timeouts: u64,
    pub status_timeouts: u64,
    pub clamped: u64,
    pub nonfinite_cmds: u64,
    pub stale_dropped: u64,
    /// Commands for a step not yet published (refused).
    pub future_cmds: u64,
    /// Real time: zero commands that superseded a robot's previous command.
    pub holds: u64,
    pub malformed: u64,
    /// `cmd_vel` samples dropped because their writer is not the robot's controller.
    pub foreign_cmds: u64,
    /// Steps with some pair closer than the collision distance D, and the smallest distance seen.
    pub too_close_steps: u64,
    /// Steps with some robot outside the field.
    pub outside_field_steps: u64,
    /// Lockstep: times a step's poses were re-sent because some answer was missing.
    pub rerequests: u64,
    /// Real-time mode: timer ticks that were late by more than a period.
    pub missed_ticks: u64,
    /// Real-time mode: pose publish → first cmd_vel for that step, per robot, for the steps after
    /// step 0 (step 0 is the start-up handshake: it is re-sent until every robot has answered,
    /// and its answer time is discovery's, not the control loop's).
    pub latencies: Vec<Vec<Duration>>,
    pub wall_time: Duration,
    /// False if stopped by the shutdown signal before the duration was reached.
    pub completed: bool,
    /// Each robot's battery energy at the end (J; empty with batteries off).
    pub battery_j: Vec<f64>,
    /// Steps each robot spent landed at its base (batteries on).
    pub landed_steps: Vec<u64>,
}

/// Why a run cannot be set up.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SimSetupError {
    #[error("{0}")]
    Clock(#[from] crate::conv::ClockError),
    #[error("--duration-s {duration_s}: must be at least one step ({dt_s} s)")]
    TooShort { duration_s: f64, dt_s: f64 },
    #[error("--duration-s {duration_s}: {steps} steps of {dt_s} s exceed {}", crate::window::MAX_STEP)]
    TooLong { duration_s: f64, dt_s: f64, steps: f64 },
}

/// Lockstep: what the shell does while a step waits ([`SimCore::lockstep_wait`]).
#[derive(Clone, Debug, PartialEq)]
pub enum Wait {
    Nothing,
    /// Re-send step k's poses.
    Resend,
    /// Give up: these nodes did not answer.
    Fail(Vec<Suspect>),
}

/// A node that has not answered the step a lockstep run waits for.
#[derive(Clone, Debug, PartialEq)]
pub struct Suspect {
    /// `robot_N/coverage_controller` or `region_J/density_server`.
    pub node: String,
    /// The topic whose writer tells whether the node is still discovered.
    pub topic: String,
    pub what: String,
}

/// Per-robot health as the diagnostics report it.
#[derive(Clone, Debug, Default)]
pub struct RobotState {
    pub speed_mps: f64,
    pub clamped: u64,
    pub cmd_timeouts: u64,
    pub last_cmd_rx: Option<Moment>,
}

/// The simulator without I/O.
pub struct SimCore {
    pub mode: Mode,
    pub plan: Layer1Plan,
    pub clock: StepClock,
    /// Steps to run.
    pub steps: u64,
    /// The step count and the record rule (the headless runner's).
    schedule: StepPlan,
    /// Region statuses come at these steps (lockstep waits for them only there).
    zeta_every: u64,
    umax: f64,
    keep_trajectory: bool,
    /// The step whose poses were published last (lockstep: the step being waited for).
    pub k: u64,
    pub pos: Vec<Vec2>,
    travel: Vec<f64>,
    min_d: f64,
    pub zeta_parts: Vec<(f64, f64)>,
    pub last_ctl: Vec<Option<ControllerStatus>>,
    cmds: Vec<Option<Vec2>>,
    status_seen: Vec<bool>,
    /// Real time: the latest command per robot (step, u, when).
    latest_cmd: Vec<Option<(u64, Vec2, Moment)>>,
    answered_step: Vec<Option<u64>>,
    sent_at: std::collections::VecDeque<(u64, Moment)>,
    /// Lockstep: when step k was published and last re-requested; whether its command timeout
    /// was already counted.
    step_sent: Moment,
    last_request: Moment,
    timeout_counted: bool,
    pub robots: Vec<RobotState>,
    rec: Recorder,
    warn_close: RateLimited,
    warn_outside: RateLimited,
    warn_clamp: RateLimited,
    warn_timeout: RateLimited,
    warn_empty: RateLimited,
    /// Batteries (`adaptive.battery`): the model, each robot's energy and whether it is landed.
    pub battery: Option<SimBatteries>,
    /// The operator's commands ([`crate::operator`]): applied to every integration from the one
    /// after the change on (both modes: the step being waited for in lockstep, the next tick in
    /// real time).
    pub operator: OperatorState,
    pub out: SimOutcome,
}

/// swarm_sim's batteries: the physics only ([`coverage_core::battery::BatteryModel::physics_step`]).
/// A robot within the landing radius of its base with a zero command is landed: it charges;
/// every other robot flies and drains. Robot i of n starts with the model's initial charge.
#[derive(Clone, Debug)]
pub struct SimBatteries {
    pub model: coverage_core::battery::BatteryModel,
    pub energy_j: Vec<f64>,
    pub landed: Vec<bool>,
}

impl SimCore {
    /// A run of `duration_s` of `plan`, robots at their bases, step 0 published at `now`.
    pub fn new(
        mode: Mode,
        plan: Layer1Plan,
        duration_s: f64,
        record_every_step: bool,
        keep_trajectory: bool,
        now: Moment,
    ) -> Result<SimCore, SimSetupError> {
        let clock = StepClock::new(plan.dt_s)?;
        let dt = plan.dt_s;
        if !(duration_s.is_finite() && duration_s >= dt) {
            return Err(SimSetupError::TooShort { duration_s, dt_s: dt });
        }
        let every = if record_every_step { 1 } else { plan.record_every };
        let schedule = StepPlan::new(duration_s, dt, every);
        if schedule.steps > crate::window::MAX_STEP {
            return Err(SimSetupError::TooLong { duration_s, dt_s: dt, steps: (duration_s / dt).round() });
        }
        let steps = schedule.steps;
        let (n, l) = (plan.robots(), plan.l());
        let mut record = plan.record_skeleton(duration_s);
        record.engine = match mode {
            Mode::Lockstep => "dds-lockstep",
            Mode::Realtime => "dds-realtime",
        }
        .into();
        let pos = plan.bases.clone();
        let min_d = min_pairwise_distance(&pos);
        let mut c = SimCore {
            mode,
            clock,
            steps,
            schedule,
            zeta_every: plan.record_every.max(1),
            umax: plan.control.cbf.max_speed_mps,
            keep_trajectory,
            k: 0,
            travel: vec![0.0; n],
            min_d,
            zeta_parts: vec![(0.0, 0.0); l],
            last_ctl: vec![None; n],
            cmds: vec![None; n],
            status_seen: vec![false; l],
            latest_cmd: vec![None; n],
            answered_step: vec![None; n],
            sent_at: std::collections::VecDeque::from([(0, now)]),
            step_sent: now,
            last_request: now,
            timeout_counted: false,
            robots: vec![RobotState::default(); n],
            rec: Recorder::new(n, l),
            warn_close: RateLimited::default(),
            warn_outside: RateLimited::default(),
            warn_clamp: RateLimited::default(),
            warn_timeout: RateLimited::default(),
            warn_empty: RateLimited::default(),
            battery: None,
            operator: OperatorState::new(n),
            out: SimOutcome {
                record,
                steps: 0,
                trajectory: Vec::new(),
                cmd_timeouts: 0,
                status_timeouts: 0,
                clamped: 0,
                nonfinite_cmds: 0,
                stale_dropped: 0,
                future_cmds: 0,
                holds: 0,
                malformed: 0,
                foreign_cmds: 0,
                too_close_steps: 0,
                outside_field_steps: 0,
                rerequests: 0,
                missed_ticks: 0,
                latencies: vec![Vec::new(); n],
                wall_time: Duration::ZERO,
                completed: false,
                battery_j: Vec::new(),
                landed_steps: Vec::new(),
            },
            pos,
            plan,
        };
        if c.keep_trajectory {
            c.out.trajectory.push(c.pos.clone());
        }
        c.check_safety(now);
        Ok(c)
    }

    /// Robots that start where they are measured, not at their bases (a vehicle backend: the
    /// mission's step 0 is after the take-off).
    pub fn place(&mut self, measured: &[Vec2], now: Moment) {
        for (p, m) in self.pos.iter_mut().zip(measured) {
            *p = *m;
        }
        self.min_d = min_pairwise_distance(&self.pos);
        if let Some(t) = self.out.trajectory.first_mut() {
            t.clone_from(&self.pos);
        }
        self.check_safety(now);
    }

    /// Turns the batteries on (robots at their bases, landed).
    pub fn enable_batteries(&mut self, model: coverage_core::battery::BatteryModel) {
        let n = self.n();
        let energy_j = (0..n).map(|i| model.cfg.initial_energy_j(i, n)).collect();
        self.battery = Some(SimBatteries { model, energy_j, landed: vec![true; n] });
        self.out.landed_steps = vec![0; n];
    }

    pub fn n(&self) -> usize {
        self.pos.len()
    }

    pub fn l(&self) -> usize {
        self.zeta_parts.len()
    }

    /// Whether every robot has commanded (real time: at least once; lockstep: step k).
    pub fn all_commanded(&self) -> bool {
        match self.mode {
            Mode::Lockstep => self.cmds.iter().all(Option::is_some),
            Mode::Realtime => self.latest_cmd.iter().all(Option::is_some),
        }
    }

    /// Lockstep: step k has everything it waits for.
    pub fn complete(&self) -> bool {
        self.all_commanded() && self.status_seen.iter().all(|s| *s)
    }

    /// Robots (1-based) without a command, regions without a status (lockstep), for messages.
    pub fn missing(&self) -> (Vec<usize>, Vec<usize>) {
        let robots = match self.mode {
            Mode::Lockstep => (0..self.n()).filter(|&i| self.cmds[i].is_none()).map(|i| i + 1).collect(),
            Mode::Realtime => (0..self.n()).filter(|&i| self.latest_cmd[i].is_none()).map(|i| i + 1).collect(),
        };
        let regions =
            (0..self.l()).filter(|&j| self.mode == Mode::Lockstep && !self.status_seen[j]).map(|j| j + 1).collect();
        (robots, regions)
    }

    /// Robot `i`'s (0-based) decoded command.
    pub fn on_cmd(&mut self, i: usize, m: &TwistStamped, now: Moment) -> Result<(), Refusal> {
        let Some(s) = self.clock.step(&m.header.stamp) else {
            return Err(Refusal::NotAStep(m.header.stamp));
        };
        if m.header.frame_id != crate::conv::FRAME {
            return Err(Refusal::Frame(m.header.frame_id.clone()));
        }
        if s > self.k {
            self.out.future_cmds += 1;
            return Err(Refusal::FutureCommand { step: s, now: self.k });
        }
        self.robots[i].last_cmd_rx = Some(now);
        let mut u = velocity(m);
        if !(u.x.is_finite() && u.y.is_finite()) {
            self.out.nonfinite_cmds += 1;
            log::warn!("robot {}: dropped a non-finite command ({}, {}): zero for step {s}", i + 1, u.x, u.y);
            u = v2(0.0, 0.0);
        } else if u.x.abs() > self.umax || u.y.abs() > self.umax {
            self.out.clamped += 1;
            self.robots[i].clamped += 1;
            let (umax, id) = (self.umax, i + 1);
            let (ux, uy) = (u.x, u.y);
            if self.mode == Mode::Realtime {
                self.warn_clamp.warn(now, || format!("robot {id}: command ({ux}, {uy}) clamped to ±{umax} m/s"));
            } else {
                log::debug!("robot {id}: clamped ({ux}, {uy}) to ±{umax}");
            }
            u = v2(u.x.clamp(-self.umax, self.umax), u.y.clamp(-self.umax, self.umax));
        }
        match self.mode {
            Mode::Lockstep => {
                if s == self.k && self.cmds[i].is_none() {
                    self.cmds[i] = Some(u);
                } else if s != self.k {
                    self.out.stale_dropped += 1;
                    log::debug!("robot {}: dropped command of step {s} (now {})", i + 1, self.k);
                }
            }
            Mode::Realtime => {
                let newer = self.answered_step[i].is_none_or(|a| s > a);
                let hold = self.answered_step[i] == Some(s) && u == v2(0.0, 0.0);
                if newer {
                    self.answered_step[i] = Some(s);
                    if let Some((_, at)) = self.sent_at.iter().find(|(sk, _)| *sk == s && s > 0) {
                        self.out.latencies[i].push(now.saturating_duration_since(*at));
                    }
                    self.latest_cmd[i] = Some((s, u, now));
                } else if hold {
                    self.out.holds += 1;
                    self.latest_cmd[i] = Some((s, u, now));
                    log::info!("robot {}: hold (zero command for step {s})", i + 1);
                } else {
                    self.out.stale_dropped += 1;
                }
            }
        }
        Ok(())
    }

    /// Region `j`'s (0-based) validated status.
    pub fn on_region_status(&mut self, j: usize, m: &RegionStatus) {
        if self.mode == Mode::Realtime || (m.step == self.k && !self.status_seen[j]) {
            self.status_seen[j] = self.mode == Mode::Lockstep;
            self.zeta_parts[j] = (m.density_integral, m.model_integral);
        } else if m.step != self.k {
            self.out.stale_dropped += 1;
        }
    }

    /// Robot `i`'s (0-based) validated controller status. The status of step `steps` (the answer
    /// after the last applied step) holds the run's final counts.
    pub fn on_ctl_status(&mut self, i: usize, m: ControllerStatus) {
        if m.step <= self.steps && self.last_ctl[i].as_ref().is_none_or(|c| m.step >= c.step) {
            self.last_ctl[i] = Some(m);
        }
    }

    /// Whether every controller's status of the final step is in (the record's solver counts).
    pub fn final_statuses_in(&self) -> bool {
        self.last_ctl.iter().all(|c| c.as_ref().is_some_and(|c| c.step == self.steps))
    }

    /// Lockstep, while step k is incomplete (called every `resend` or so): re-request the step
    /// (its poses are re-sent; density servers and controllers answer a re-sent step from their
    /// caches) once `resend` has passed since it was published or last re-requested; count and
    /// warn once the command timeout has passed; fail once `give_up` has passed, naming what
    /// is missing. A missing command is never replaced by another one.
    pub fn lockstep_wait(&mut self, now: Moment, resend: Duration, cmd_timeout: Duration, give_up: Duration) -> Wait {
        if self.mode != Mode::Lockstep || self.complete() {
            return Wait::Nothing;
        }
        let waited = now.saturating_duration_since(self.step_sent);
        if waited >= give_up {
            return Wait::Fail(self.suspects());
        }
        if waited >= cmd_timeout && !self.timeout_counted {
            self.timeout_counted = true;
            let k = self.k;
            let (robots, regions) = self.missing();
            for &id in &robots {
                self.out.cmd_timeouts += 1;
                self.robots[id - 1].cmd_timeouts += 1;
            }
            self.out.status_timeouts += regions.len() as u64;
            log::warn!(
                "lockstep: step {k} still waits after {cmd_timeout:?} for the commands of robots {robots:?} and the \
                 statuses of regions {regions:?}: re-requesting it every {resend:?}, failing after {give_up:?}"
            );
        }
        if now.saturating_duration_since(self.last_request) >= resend {
            self.last_request = now;
            self.out.rerequests += 1;
            return Wait::Resend;
        }
        Wait::Nothing
    }

    /// The nodes that have not answered step k (lockstep), most likely culprit first: the density
    /// server of a region whose status is missing or none of whose robots answered (its robots
    /// have no patch to answer with), else each silent robot's controller.
    pub fn suspects(&self) -> Vec<Suspect> {
        let k = self.k;
        let (robots, regions) = self.missing();
        let mut out = Vec::new();
        let mut covered = vec![false; self.n()];
        for j in 0..self.l() {
            let mine: Vec<usize> =
                (0..self.n()).filter(|&i| self.plan.region_of_robot[i] == j).map(|i| i + 1).collect();
            let all_silent = !mine.is_empty() && mine.iter().all(|id| robots.contains(id));
            let status_missing = regions.contains(&(j + 1));
            if !(all_silent || status_missing) {
                continue;
            }
            let what = match (status_missing, all_silent) {
                (true, true) => format!("no status and no command from any of its robots {mine:?} for step {k}"),
                (true, false) => format!("no status for step {k}"),
                _ => format!("no command from any of its robots {mine:?} for step {k} (no patches?)"),
            };
            out.push(Suspect {
                node: format!("region_{}/density_server", j + 1),
                topic: crate::topics::region_status(j + 1),
                what,
            });
            // A region of one robot: its controller is as likely.
            if all_silent && mine.len() > 1 {
                mine.iter().for_each(|id| covered[id - 1] = true);
            }
        }
        for &id in &robots {
            if !covered[id - 1] {
                out.push(Suspect {
                    node: format!("robot_{id}/coverage_controller"),
                    topic: crate::topics::cmd_vel(id),
                    what: format!("no command for step {k}"),
                });
            }
        }
        out
    }

    /// The lockstep failure message: every suspect with whether a writer of its topic is still
    /// discovered (`alive`), after `waited`.
    pub fn failure_message(&self, suspects: &[Suspect], waited: Duration, alive: impl Fn(&str) -> bool) -> String {
        let parts: Vec<String> = suspects
            .iter()
            .map(|s| {
                let state = if alive(&s.topic) {
                    format!(
                        "a writer of {} is still discovered (the node is stopped or hung, or died less than a DDS \
                         lease ago)",
                        s.topic
                    )
                } else {
                    format!("no writer of {} is discovered (the node is gone)", s.topic)
                };
                format!("{}: {} for {:.1} s; {state}", s.node, s.what, waited.as_secs_f64())
            })
            .collect();
        format!(
            "lockstep: step {} incomplete after {:.1} s (re-requested {} times in the run): {}",
            self.k,
            waited.as_secs_f64(),
            self.out.rerequests,
            parts.join("; ")
        )
    }

    /// Lockstep: how long step k has waited.
    pub fn waited(&self, now: Moment) -> Duration {
        now.saturating_duration_since(self.step_sent)
    }

    /// Step k is complete: records it; returns false when it was the last (the run is done).
    pub fn record_step(&mut self) -> bool {
        let k = self.k;
        if self.schedule.records(k) {
            let (z, per) = zeta(&self.zeta_parts);
            self.rec.sample(k as f64 * self.plan.dt_s, z, &per, &self.pos);
        }
        if k == self.steps {
            self.out.completed = true;
            return false;
        }
        true
    }

    /// Integrates step k → k + 1 with this step's commands (lockstep) or the latest ones (real
    /// time, zero once older than `cmd_timeout`); returns the new step k + 1, whose poses the
    /// shell publishes.
    pub fn advance(&mut self, cmd_timeout: Duration, now: Moment) -> u64 {
        let us = self.step_commands(cmd_timeout, now);
        let dt = self.plan.dt_s;
        for (i, u) in us.iter().enumerate() {
            self.robots[i].speed_mps = u.norm();
            integrate(&mut self.pos[i], &mut self.travel[i], *u, dt);
        }
        self.after_move(&us, now)
    }

    /// Step k → k + 1 where the robots are real: the positions are the measured ones (`measured`,
    /// robot order), the travel is what they flew; the commands are those [`SimCore::advance`]
    /// would apply (which the vehicle backend has been flying). Returns the new step k + 1.
    pub fn advance_measured(&mut self, measured: &[Vec2], cmd_timeout: Duration, now: Moment) -> u64 {
        let us = self.step_commands(cmd_timeout, now);
        for (i, p) in measured.iter().enumerate().take(self.n()) {
            self.robots[i].speed_mps = us[i].norm();
            self.travel[i] += (*p - self.pos[i]).norm();
            self.pos[i] = *p;
        }
        self.after_move(&us, now)
    }

    /// Robot `i`'s (0-based) latest command in real time, None once older than `cmd_timeout` or
    /// before the first one (a vehicle backend hovers then).
    pub fn latest_command(&self, i: usize, cmd_timeout: Duration, now: Moment) -> Option<Vec2> {
        match self.latest_cmd.get(i).copied().flatten() {
            Some((_, u, at)) if now.saturating_duration_since(at) <= cmd_timeout => Some(u),
            _ => None,
        }
    }

    /// The command of every robot for step k: lockstep its own, real time the latest (zero once
    /// older than `cmd_timeout`, counted and warned).
    fn step_commands(&mut self, cmd_timeout: Duration, now: Moment) -> Vec<Vec2> {
        let mut us = self.controller_commands(cmd_timeout, now);
        self.apply_operator(&mut us);
        us
    }

    /// The operator state over the controllers' commands: zero for a paused or emergency-stopped
    /// robot, the way home ([`crate::operator::home_command`], at most the actuator limit) for a
    /// landing one or one sent home.
    fn apply_operator(&self, us: &mut [Vec2]) {
        if self.operator.is_normal() {
            return;
        }
        for (i, u) in us.iter_mut().enumerate() {
            *u = match self.operator.action(i + 1) {
                Action::Follow => *u,
                Action::Hold | Action::Stop => v2(0.0, 0.0),
                Action::Home => home_command(self.pos[i], self.plan.bases[i], HOME_GAIN_PER_S, self.umax),
            };
        }
    }

    fn controller_commands(&mut self, cmd_timeout: Duration, now: Moment) -> Vec<Vec2> {
        let n = self.n();
        match self.mode {
            // Only complete steps advance in lockstep: every command is there.
            Mode::Lockstep => self.cmds.iter().map(|c| c.unwrap_or_else(|| v2(0.0, 0.0))).collect(),
            Mode::Realtime => (0..n)
                .map(|i| match self.latest_cmd[i] {
                    Some((_, u, at)) if now.saturating_duration_since(at) <= cmd_timeout => u,
                    Some(_) => {
                        self.out.cmd_timeouts += 1;
                        self.robots[i].cmd_timeouts += 1;
                        let id = i + 1;
                        self.warn_timeout
                            .warn(now, || format!("robot {id}: latest cmd_vel older than {cmd_timeout:?}: zero"));
                        v2(0.0, 0.0)
                    }
                    None => v2(0.0, 0.0),
                })
                .collect(),
        }
    }

    /// After the robots moved with `us`: batteries, step k + 1, safety, bookkeeping.
    fn after_move(&mut self, us: &[Vec2], now: Moment) -> u64 {
        if let Some(b) = self.battery.as_mut() {
            for (i, u) in us.iter().enumerate() {
                let at_base = (self.pos[i] - self.plan.bases[i]).norm() <= b.model.cfg.landing_radius_m;
                b.landed[i] = at_base && *u == v2(0.0, 0.0);
                b.energy_j[i] = b.model.physics_step(b.energy_j[i], *u, b.landed[i]);
                self.out.landed_steps[i] += u64::from(b.landed[i]);
                if b.energy_j[i] <= 0.0 {
                    let id = i + 1;
                    self.warn_empty.warn(now, || format!("robot {id}: battery empty"));
                }
            }
        }
        self.k += 1;
        let d = min_pairwise_distance(&self.pos);
        self.min_d = self.min_d.min(d);
        self.check_safety(now);
        if self.keep_trajectory {
            self.out.trajectory.push(self.pos.clone());
        }
        self.cmds.iter_mut().for_each(|c| *c = None);
        let k = self.k;
        self.status_seen.iter_mut().for_each(|s| *s = !k.is_multiple_of(self.zeta_every));
        self.sent_at.push_back((k, now));
        (self.step_sent, self.last_request, self.timeout_counted) = (now, now, false);
        while self.sent_at.len() > 64 {
            self.sent_at.pop_front();
        }
        k
    }

    /// The safety checks of the current positions: a pair closer than D, a robot outside F.
    fn check_safety(&mut self, now: Moment) {
        let dmin = self.plan.control.cbf.collision_distance_m;
        let d = min_pairwise_distance(&self.pos);
        let k = self.k;
        if d < dmin {
            self.out.too_close_steps += 1;
            let pairs: Vec<(usize, usize)> = (0..self.n())
                .flat_map(|i| (i + 1..self.n()).map(move |j| (i, j)))
                .filter(|&(i, j)| (self.pos[i] - self.pos[j]).norm() < dmin)
                .map(|(i, j)| (i + 1, j + 1))
                .collect();
            self.warn_close
                .warn(now, || format!("safety: step {k}: robots {pairs:?} closer than D = {dmin} m (min {d:.4} m)"));
        }
        let f = &self.plan.field;
        let out: Vec<usize> = (0..self.n())
            .filter(|&i| {
                let p = self.pos[i];
                !(p.x >= f.min.x && p.x <= f.max.x && p.y >= f.min.y && p.y <= f.max.y)
            })
            .map(|i| i + 1)
            .collect();
        if !out.is_empty() {
            self.out.outside_field_steps += 1;
            self.warn_outside.warn(now, || format!("safety: step {k}: robots {out:?} outside the field"));
        }
    }

    /// The swarm's health as `/diagnostics` reports it; `mode` names the backend's mode, `now` is
    /// the node's clock (the real-time factor is sim time over it).
    pub fn health(&self, mode: &'static str, cmd_timeout: Duration, now: Moment, malformed: u64) -> SwarmHealth {
        let robots = (0..self.n())
            .map(|i| {
                let r = &self.robots[i];
                let mut h = RobotHealth {
                    position: [self.pos[i].x, self.pos[i].y],
                    speed_mps: r.speed_mps,
                    cmd_age_s: r.last_cmd_rx.map(|t| now.saturating_duration_since(t).as_secs_f64()),
                    clamped: r.clamped,
                    cmd_timeouts: r.cmd_timeouts,
                    ..RobotHealth::default()
                };
                if let Some(c) = &self.last_ctl[i] {
                    (h.qp_solves, h.qp_fallbacks, h.stale_events) = (c.qp_solves, c.qp_fallbacks, c.stale_events);
                    (h.input_age_s, h.inside_region) = (c.input_age_s, c.inside_region);
                }
                h
            })
            .collect();
        let sim_t = self.k as f64 * self.plan.dt_s;
        let o = &self.out;
        SwarmHealth {
            mode,
            step: self.k,
            sim_time_s: sim_t,
            real_time_factor: sim_t / now.since_origin().as_secs_f64().max(1e-9),
            zeta_parts: self.zeta_parts.clone(),
            cmd_timeouts: o.cmd_timeouts,
            status_timeouts: o.status_timeouts,
            nonfinite_cmds: o.nonfinite_cmds,
            malformed,
            stale_dropped: o.stale_dropped,
            foreign_cmds: 0,
            missed_ticks: o.missed_ticks,
            too_close_steps: o.too_close_steps,
            min_distance_m: self.min_distance(),
            outside_field_steps: o.outside_field_steps,
            cmd_timeout_s: cmd_timeout.as_secs_f64(),
            robots,
        }
    }

    /// Smallest pairwise distance over the run so far.
    pub fn min_distance(&self) -> f64 {
        self.min_d
    }

    /// Each robot's solver counts as of its controller's latest status (zero before one came).
    pub fn solver_counts(&self) -> Vec<CbfStats> {
        self.last_ctl
            .iter()
            .map(|c| {
                c.as_ref().map_or_else(CbfStats::default, |c| CbfStats {
                    solves: c.qp_solves,
                    clamped: c.qp_clamped,
                    solved: c.qp_solved,
                    almost_solved: c.qp_almost_solved,
                    fallbacks: c.qp_fallbacks,
                    binding_rows_total: c.qp_binding_rows_total,
                    max_iterations: c.qp_max_iterations,
                })
            })
            .collect()
    }

    /// The finished record: samples, travel, distance and each controller's solver counts as of
    /// its latest status (lockstep: the status of the final step, exactly the run's).
    pub fn finish(mut self, wall: Duration) -> SimOutcome {
        self.out.steps = self.k;
        self.out.battery_j = self.battery.as_ref().map(|b| b.energy_j.clone()).unwrap_or_default();
        self.rec.samples.t_s.shrink_to_fit();
        let qp = self.solver_counts();
        let mut out = self.out;
        out.record.samples = self.rec.samples;
        out.record.travel_m = self.travel;
        out.record.min_distance_m = self.min_d;
        out.record.qp = qp;
        out.wall_time = wall;
        out.record.wall_time_s = wall.as_secs_f64();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::twist_stamped;
    use crate::driver::Refused;

    fn plan() -> Layer1Plan {
        crate::test_support::paper(3, 0).2
    }

    fn status(j: usize, k: u64) -> RegionStatus {
        RegionStatus {
            step: k,
            region_index: j as u32 + 1,
            density_integral: 1.0,
            model_integral: 2.0,
            ..Default::default()
        }
    }

    #[test]
    fn lockstep_waits_for_every_command_and_the_record_interval_statuses() {
        let t0 = Moment::ZERO;
        let mut c = SimCore::new(Mode::Lockstep, plan(), 0.2, false, false, t0).unwrap();
        let stamp = |k| c.clock.stamp(k);
        let (s0, s1) = (stamp(0), stamp(1));
        for i in 0..5 {
            c.on_cmd(i, &twist_stamped(v2(0.1, 0.0), s0), t0).unwrap();
        }
        assert!(!c.complete(), "robot 6 missing");
        c.on_cmd(5, &twist_stamped(v2(0.1, 0.0), s0), t0).unwrap();
        assert!(!c.complete(), "statuses of step 0 missing");
        for j in 0..3 {
            c.on_region_status(j, &status(j, 0));
        }
        assert!(c.complete());
        assert!(c.record_step());
        assert_eq!(c.advance(Duration::from_secs(2), t0), 1);
        // Step 1 is not a record-interval step (every 5th): commands alone complete it; a second
        // command of the same step and a command of step 0 change nothing.
        for i in 0..6 {
            c.on_cmd(i, &twist_stamped(v2(-0.1, 0.0), s1), t0).unwrap();
        }
        c.on_cmd(0, &twist_stamped(v2(1.0, 1.0), s1), t0).unwrap();
        c.on_cmd(0, &twist_stamped(v2(1.0, 1.0), s0), t0).unwrap();
        assert!(c.complete());
        assert_eq!(c.out.stale_dropped, 1);
        let before = c.pos.clone();
        c.advance(Duration::from_secs(2), t0);
        assert_eq!(c.pos[0], before[0] + v2(-0.1, 0.0) * c.plan.dt_s);
    }

    #[test]
    fn a_command_for_a_step_not_yet_published_is_refused_and_changes_nothing() {
        let t0 = Moment::ZERO;
        for mode in [Mode::Lockstep, Mode::Realtime] {
            let mut c = SimCore::new(mode, plan(), 1.0, false, false, t0).unwrap();
            let far = c.clock.stamp(5_000_000);
            assert_eq!(
                c.on_cmd(0, &twist_stamped(v2(1.0, 0.0), far), t0).unwrap_err().kind(),
                crate::inbox::DropKind::OutOfWindow
            );
            assert_eq!(c.out.future_cmds, 1);
            // The real command of step 0 still counts.
            c.on_cmd(0, &twist_stamped(v2(0.5, 0.0), c.clock.stamp(0)), t0).unwrap();
            for i in 1..6 {
                c.on_cmd(i, &twist_stamped(v2(0.0, 0.0), c.clock.stamp(0)), t0).unwrap();
            }
            for j in 0..3 {
                c.on_region_status(j, &status(j, 0));
            }
            let p0 = c.pos[0];
            c.advance(Duration::from_secs(2), t0);
            assert_eq!(c.pos[0], p0 + v2(0.5, 0.0) * c.plan.dt_s, "{mode:?}");
        }
    }

    #[test]
    fn real_time_hold_stops_the_robot_at_once() {
        let t0 = Moment::ZERO;
        let mut c = SimCore::new(Mode::Realtime, plan(), 10.0, false, false, t0).unwrap();
        for i in 0..6 {
            c.on_cmd(i, &twist_stamped(v2(0.5, 0.5), c.clock.stamp(0)), t0).unwrap();
        }
        let timeout = Duration::from_secs(2);
        c.advance(timeout, t0);
        c.advance(timeout, t0);
        // Robot 1's controller went stale: a zero command for step 0, the step it answered last.
        c.on_cmd(0, &twist_stamped(v2(0.0, 0.0), c.clock.stamp(0)), t0).unwrap();
        assert_eq!(c.out.holds, 1);
        let p = c.pos.clone();
        c.advance(timeout, t0);
        assert_eq!(c.pos[0], p[0], "robot 1 holds");
        assert_ne!(c.pos[1], p[1], "robot 2 keeps its command");
        // A non-zero command for an old step is no hold.
        c.on_cmd(1, &twist_stamped(v2(1.0, 0.0), c.clock.stamp(0)), t0).unwrap();
        assert_eq!((c.out.holds, c.out.stale_dropped), (1, 1));
    }

    /// Step 0 is re-sent until every robot has answered: its answer time is start-up, not the
    /// control loop, and stays out of the latency figures; later steps are measured from their
    /// publication.
    #[test]
    fn real_time_latencies_leave_out_the_start_up_step() {
        let t0 = Moment::ZERO;
        let mut c = SimCore::new(Mode::Realtime, plan(), 10.0, false, false, t0).unwrap();
        let late = t0 + Duration::from_millis(900);
        for i in 0..6 {
            c.on_cmd(i, &twist_stamped(v2(0.1, 0.0), c.clock.stamp(0)), late).unwrap();
        }
        assert!(c.out.latencies.iter().all(Vec::is_empty), "{:?}", c.out.latencies);
        let t1 = late + Duration::from_millis(20);
        c.advance(Duration::from_secs(2), t1);
        c.on_cmd(0, &twist_stamped(v2(0.1, 0.0), c.clock.stamp(1)), t1 + Duration::from_millis(3)).unwrap();
        assert_eq!(c.out.latencies[0], vec![Duration::from_millis(3)]);
    }

    #[test]
    fn pairs_closer_than_d_and_robots_outside_the_field_are_counted() {
        let t0 = Moment::ZERO;
        let mut p = plan();
        p.bases[1] = p.bases[0] + v2(0.1, 0.0);
        p.bases[2] = v2(p.field.max.x + 1.0, 0.0);
        let c = SimCore::new(Mode::Lockstep, p, 1.0, false, false, t0).unwrap();
        assert_eq!((c.out.too_close_steps, c.out.outside_field_steps), (1, 1));
        assert!((c.min_distance() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn the_final_counts_are_those_of_the_status_after_the_last_step() {
        let t0 = Moment::ZERO;
        let mut c = SimCore::new(Mode::Lockstep, plan(), 0.02, false, false, t0).unwrap();
        assert_eq!(c.steps, 1);
        let st = |step, solves| ControllerStatus { step, qp_solves: solves, qp_clamped: solves, ..Default::default() };
        for i in 0..6 {
            c.on_ctl_status(i, st(0, 0));
        }
        assert!(!c.final_statuses_in());
        for i in 0..6 {
            c.on_ctl_status(i, st(1, 1));
            c.on_ctl_status(i, st(0, 0)); // an older one arriving late changes nothing
        }
        assert!(c.final_statuses_in());
        let out = c.finish(Duration::ZERO);
        assert!(out.record.qp.iter().all(|q| q.solves == 1 && q.clamped == 1));
    }

    /// Step 0 with every robot but `silent` commanded `u` and every region's status in.
    fn all_but(c: &mut SimCore, silent: &[usize], u: Vec2, t: Moment) {
        let s = c.clock.stamp(c.k);
        for i in (0..c.n()).filter(|i| !silent.contains(i)) {
            c.on_cmd(i, &twist_stamped(u, s), t).unwrap();
        }
        for j in 0..c.l() {
            c.on_region_status(j, &status(j, c.k));
        }
    }

    #[test]
    fn lockstep_never_substitutes_a_missing_command_it_re_requests_the_step() {
        let t0 = Moment::ZERO;
        let ms = Duration::from_millis;
        let (resend, timeout, give_up) = (ms(250), ms(2000), ms(10_000));
        let mut c = SimCore::new(Mode::Lockstep, plan(), 1.0, false, false, t0).unwrap();
        all_but(&mut c, &[5], v2(0.1, 0.0), t0);
        assert_eq!(c.lockstep_wait(t0 + ms(100), resend, timeout, give_up), Wait::Nothing);
        assert_eq!(c.lockstep_wait(t0 + ms(250), resend, timeout, give_up), Wait::Resend);
        assert_eq!(c.lockstep_wait(t0 + ms(400), resend, timeout, give_up), Wait::Nothing);
        assert_eq!(c.lockstep_wait(t0 + ms(500), resend, timeout, give_up), Wait::Resend);
        // Past the command timeout: counted once, warned, still waiting (no zero command).
        assert_eq!(c.lockstep_wait(t0 + ms(2100), resend, timeout, give_up), Wait::Resend);
        assert_eq!(c.lockstep_wait(t0 + ms(2400), resend, timeout, give_up), Wait::Resend);
        assert_eq!((c.out.cmd_timeouts, c.robots[5].cmd_timeouts, c.out.rerequests), (1, 1, 4));
        assert!(!c.complete(), "robot 6's command is still awaited");
        // It comes at last (an answer to a re-sent step): the step uses it.
        c.on_cmd(5, &twist_stamped(v2(0.0, -0.2), c.clock.stamp(0)), t0 + ms(3000)).unwrap();
        assert!(c.complete());
        assert_eq!(c.lockstep_wait(t0 + ms(3000), resend, timeout, give_up), Wait::Nothing);
        let p5 = c.pos[5];
        c.advance(timeout, t0 + ms(3000));
        assert_eq!(c.pos[5], p5 + v2(0.0, -0.2) * c.plan.dt_s, "the late command, not zero");
        // The next step's clock starts at its own publication.
        assert_eq!(c.lockstep_wait(t0 + ms(3100), resend, timeout, give_up), Wait::Nothing);
    }

    #[test]
    fn lockstep_gives_up_after_its_timeout_naming_the_silent_controller() {
        let t0 = Moment::ZERO;
        let ms = Duration::from_millis;
        let p = plan();
        // A robot of a region with several robots.
        let silent = (0..p.robots())
            .find(|&i| p.region_of_robot.iter().filter(|&&j| j == p.region_of_robot[i]).count() > 1)
            .expect("a shared region");
        let mut c = SimCore::new(Mode::Lockstep, p, 1.0, false, false, t0).unwrap();
        all_but(&mut c, &[silent], v2(0.1, 0.0), t0);
        let Wait::Fail(s) = c.lockstep_wait(t0 + ms(10_000), ms(250), ms(2000), ms(10_000)) else {
            panic!("no failure after the lockstep timeout")
        };
        let node = format!("robot_{}/coverage_controller", silent + 1);
        assert_eq!(s.len(), 1, "{s:?}");
        assert_eq!((s[0].node.as_str(), s[0].topic.clone()), (node.as_str(), crate::topics::cmd_vel(silent + 1)));
        let gone = c.failure_message(&s, ms(10_000), |_| false);
        assert!(gone.contains(&format!("{node}: no command for step 0 for 10.0 s")), "{gone}");
        assert!(gone.contains("the node is gone"), "{gone}");
        let alive = c.failure_message(&s, ms(10_000), |t| t == crate::topics::cmd_vel(silent + 1));
        assert!(alive.contains("still discovered"), "{alive}");
    }

    #[test]
    fn a_region_none_of_whose_robots_answered_names_its_density_server() {
        let t0 = Moment::ZERO;
        let ms = Duration::from_millis;
        let p = plan();
        let j = (0..p.l()).find(|&j| p.region_of_robot.iter().filter(|&&r| r == j).count() > 1).expect("shared");
        let mine: Vec<usize> = (0..p.robots()).filter(|&i| p.region_of_robot[i] == j).collect();
        let mut c = SimCore::new(Mode::Lockstep, p, 1.0, false, false, t0).unwrap();
        // Step 0 is a status step: region j's status is missing too.
        let s0 = c.clock.stamp(0);
        for i in (0..c.n()).filter(|i| !mine.contains(i)) {
            c.on_cmd(i, &twist_stamped(v2(0.1, 0.0), s0), t0).unwrap();
        }
        for jj in (0..c.l()).filter(|&jj| jj != j) {
            c.on_region_status(jj, &status(jj, 0));
        }
        let Wait::Fail(s) = c.lockstep_wait(t0 + ms(5000), ms(250), ms(2000), ms(5000)) else { panic!("no failure") };
        assert_eq!(s.len(), 1, "only the density server, not each of its robots: {s:?}");
        assert_eq!(s[0].node, format!("region_{}/density_server", j + 1));
        assert!(s[0].what.contains("no status"), "{:?}", s[0]);
    }

    #[test]
    fn real_time_keeps_its_command_timeout() {
        let t0 = Moment::ZERO;
        let ms = Duration::from_millis;
        let mut c = SimCore::new(Mode::Realtime, plan(), 10.0, false, false, t0).unwrap();
        for i in 0..6 {
            c.on_cmd(i, &twist_stamped(v2(0.5, 0.0), c.clock.stamp(0)), t0).unwrap();
        }
        assert_eq!(c.lockstep_wait(t0 + ms(60_000), ms(250), ms(500), ms(1000)), Wait::Nothing, "lockstep only");
        let p = c.pos.clone();
        c.advance(ms(500), t0 + ms(400));
        assert_ne!(c.pos[0], p[0], "a fresh command is applied");
        let p = c.pos.clone();
        c.advance(ms(500), t0 + ms(600));
        assert_eq!(c.pos, p, "commands older than the timeout: zero");
        assert_eq!(c.out.cmd_timeouts, 6);
    }

    #[test]
    fn an_unrepresentable_duration_is_refused() {
        let t0 = Moment::ZERO;
        let e = SimCore::new(Mode::Lockstep, plan(), 1e300, false, false, t0).err().expect("refused");
        assert!(e.to_string().contains("--duration-s"), "{e}");
        assert!(SimCore::new(Mode::Lockstep, plan(), 0.001, false, false, t0).is_err());
    }
}
