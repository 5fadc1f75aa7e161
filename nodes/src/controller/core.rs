//! The controller's logic without I/O: assignment, poses and patches in, commands and
//! statuses out; wall time is passed in (`now`), never read.
//!
//! Step k is answered once its inputs are in ([`SyncPolicy`]): its own pose, every robot's
//! position and the density patch, then `coverage::control` (teammates = the other robots of its
//! region in id order, others = every other robot in id order), the function the headless
//! `World` calls. A re-sent step that was already answered is answered again with the same
//! command, and with a status (the simulator's end-of-run read of the counters).
//!
//! Staleness: when its own pose or its patch has not arrived for `stale_after` (after the first
//! input), the controller commands zero once, stamped with the newest step it has answered or
//! seen (the simulator takes a zero command for the step it last applied as a hold), and counts a
//! stale event; fresh inputs re-arm it.

use super::{PoseSource, SyncPolicy};
use crate::assignment::{battery_of, clock_of, controller_params_of, task_of};
use crate::conv::{patch_from_msg, positions, twist_stamped, vec2, StepClock, FRAME};
use crate::refusal::Refusal;
use crate::time::Moment;
use crate::window::{StepWindow, Verdict};
use coverage_core::battery::{home_control, BatteryConfig, BatteryModel, Cycle, HomeFlight, Mode};
use coverage_core::cbf::CbfStats;
use coverage_core::coverage::{control, ControlInputs, ControllerParams, RobotTask};
use coverage_core::density::{Patch, RasterGeom, RegionRaster};
use coverage_core::geom::{v2, Vec2};
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment};
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
use coverage_msgs::sensor_msgs::BatteryState;
use coverage_msgs::std_msgs::Header;
use std::collections::VecDeque;
use std::time::Duration;

/// Inputs kept per step (a few steps, so out-of-order arrival across topics still matches).
const RING: usize = 8;

/// Counters of one controller run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ControllerOutcome {
    /// Commands computed (one per answered step).
    pub commands: u64,
    pub replays: u64,
    pub stale_events: u64,
    /// Malformed samples dropped (by topic kind).
    pub malformed_pose: u64,
    pub malformed_patch: u64,
    pub malformed_other: u64,
    pub stats: CbfStats,
    pub last_step: Option<u64>,
    /// The region (1-based) of the assignment this robot accepted.
    pub region: Option<u32>,
    /// New runs followed (a restarted simulator).
    pub resyncs: u64,
}

/// Per-robot facts given at start (node parameters); each must match the assignment.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HardwareFacts {
    pub radius_m: Option<f64>,
    pub max_speed_mps: Option<f64>,
    pub collision_distance_m: Option<f64>,
}

/// Gains set by the operator (start parameters or live sets): they win over the assignment's.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GainOverrides {
    pub approach_gain_per_s: Option<f64>,
    pub barrier_gain: Option<f64>,
}

/// What the core asks the shell to send.
#[derive(Clone, Debug, PartialEq)]
pub enum ControllerOutput {
    Cmd(TwistStamped),
    Status(ControllerStatus),
}

/// Why a controller cannot fly an assignment meant for it: its robot must not fly on it, so the
/// node stops with the reason.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AssignmentRefused {
    #[error(
        "robot {robot}: parameter {name} = {given} but the assignment of region {region} plans {planned}: \
         fix the parameter or the allocator's config"
    )]
    FactDiffers { robot: u32, name: &'static str, given: f64, region: u32, planned: f64 },
    #[error(
        "robot {robot}: the plan has batteries on (the allocator's adaptive.battery), but positions come \
         from the density patches (--pose-source patch): a robot flying home to charge gets no patches; \
         start the controller with --pose-source swarm or topic"
    )]
    BatteryNeedsPoses { robot: u32 },
    #[error("{0}")]
    Clock(#[from] crate::conv::ClockError),
}

/// The accepted assignment, as the shell needs it to publish its learned parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Accepted {
    pub region: u32,
    pub teammates: Vec<u32>,
    pub params: ControllerParams,
    pub radius_m: f64,
}

struct Task {
    /// The plan version it comes from.
    version: u32,
    task: RobotTask,
    /// Teammates' core indices, id order.
    mates: Vec<usize>,
    n: usize,
    clock: StepClock,
    plan: ControllerParams,
}

/// Keeps the newest receipt of a step: a re-sent step (start-up, the end of a run) carries the
/// same content, and its receipt time is what the staleness checks of `--sync latest` read.
fn ring_push<T>(r: &mut VecDeque<(u64, T)>, k: u64, v: T) {
    if let Some(e) = r.iter_mut().find(|(s, _)| *s == k) {
        e.1 = v;
        return;
    }
    r.push_back((k, v));
    while r.len() > RING {
        r.pop_front();
    }
}

fn ring_get<T>(r: &VecDeque<(u64, T)>, k: u64) -> Option<&T> {
    r.iter().find(|(s, _)| *s == k).map(|(_, v)| v)
}

/// The entry of the newest step ≤ k.
fn ring_latest<T>(r: &VecDeque<(u64, T)>, k: u64) -> Option<&T> {
    r.iter().filter(|(s, _)| *s <= k).max_by_key(|(s, _)| *s).map(|(_, v)| v)
}

/// The patch step k is answered with under `sync`.
fn patch_for(
    patches: &VecDeque<(u64, (RasterGeom, Patch, Moment))>,
    sync: SyncPolicy,
    stale_after: Duration,
    k: u64,
    now: Moment,
) -> Option<&(RasterGeom, Patch, Moment)> {
    match sync {
        SyncPolicy::Step => ring_get(patches, k),
        // Never a patch older than the staleness limit: the stale check has commanded zero.
        SyncPolicy::Latest => {
            ring_latest(patches, k).filter(|(_, _, rx)| now.saturating_duration_since(*rx) <= stale_after)
        }
    }
}

/// Robot N's controller without I/O.
pub struct ControllerCore {
    /// Robot N, 1-based.
    id: u32,
    pose_source: PoseSource,
    sync: SyncPolicy,
    status_every: u64,
    pub stale_after: Duration,
    facts: HardwareFacts,
    gains: GainOverrides,
    task: Option<Task>,
    own: VecDeque<(u64, (Vec2, Moment))>,
    all: VecDeque<(u64, Vec<Vec2>)>,
    patches: VecDeque<(u64, (RasterGeom, Patch, Moment))>,
    last_pose_rx: Option<Moment>,
    last_patch_rx: Option<Moment>,
    latest_pose_step: Option<u64>,
    answered: Option<(u64, Vec2)>,
    stale: bool,
    raster: Option<RegionRaster>,
    scratch: Vec<Vec2>,
    last_status: Option<(u64, u64, bool)>,
    /// Counts before the latest answered step's solve (what its status reports).
    stats_before: CbfStats,
    /// Judges input steps against the last answered one: a restarted simulator is followed.
    window: StepWindow,
    /// Per plan version newer than the task's: (ℓ, regions seen), to tell when this robot is
    /// in none of its regions (adaptive re-allocation took it out).
    versions: std::collections::BTreeMap<u32, (u32, std::collections::BTreeSet<u32>)>,
    /// The newest complete plan version leaves this robot out: it reports a heartbeat status
    /// (so the allocator hears it and can take it back in).
    excluded: Option<u32>,
    last_heartbeat: Option<Moment>,
    /// Batteries: the return rule on `/robot_N/battery_state` (None: off).
    battery: Option<CtlBattery>,
    pub out: ControllerOutcome,
}

/// The controller's battery: its config, the robot's base, the newest battery state (energy,
/// its step, whether FULL) and where the robot is in its cycle (the core's state machine).
#[derive(Clone, Debug)]
struct CtlBattery {
    cfg: BatteryConfig,
    base: Option<Vec2>,
    /// (energy J, step of its stamp).
    energy: Option<(f64, u64)>,
    full: bool,
    cycle: Cycle,
}

/// Wall time between two heartbeat statuses of a robot left out of the allocation.
pub const HEARTBEAT: Duration = Duration::from_secs(1);

impl ControllerCore {
    pub fn new(
        id: u32,
        pose_source: PoseSource,
        sync: SyncPolicy,
        status_every: u64,
        stale_after: Duration,
        facts: HardwareFacts,
        gains: GainOverrides,
    ) -> ControllerCore {
        ControllerCore {
            id,
            pose_source,
            sync,
            status_every: status_every.max(1),
            stale_after,
            facts,
            gains,
            task: None,
            own: VecDeque::new(),
            all: VecDeque::new(),
            patches: VecDeque::new(),
            last_pose_rx: None,
            last_patch_rx: None,
            latest_pose_step: None,
            answered: None,
            stale: false,
            raster: None,
            scratch: Vec::new(),
            last_status: None,
            stats_before: CbfStats::default(),
            window: StepWindow::default().following(),
            versions: Default::default(),
            excluded: None,
            last_heartbeat: None,
            battery: None,
            out: ControllerOutcome::default(),
        }
    }

    /// Turns the return rule on (the assignment's batteries turn it on; see `coverage_core::battery`).
    fn enable_battery(&mut self, cfg: BatteryConfig) {
        self.battery = Some(CtlBattery { cfg, base: None, energy: None, full: false, cycle: Cycle::default() });
    }

    /// Where the robot is in its battery cycle (None: batteries off).
    pub fn battery_mode(&self) -> Option<Mode> {
        self.battery.as_ref().map(|b| b.cycle.mode())
    }

    /// `/robot_N/battery_state`: the energy (percentage × capacity) and, landed, whether full.
    pub fn on_battery(&mut self, m: &BatteryState) -> Result<(), Refusal> {
        let Some(t) = self.task.as_ref() else { return Ok(()) };
        let Some(k) = t.clock.step(&m.header.stamp) else {
            return Err(Refusal::NotAStep(m.header.stamp));
        };
        let id = self.id;
        let Some(b) = self.battery.as_mut() else { return Ok(()) };
        if !m.percentage.is_finite() {
            return Err(Refusal::Percentage);
        }
        if b.energy.is_none_or(|(_, s)| k >= s) {
            b.energy = Some((f64::from(m.percentage) * b.cfg.capacity_j(), k));
            b.full = m.power_supply_status == BatteryState::POWER_SUPPLY_STATUS_FULL;
            if b.cycle.check_charged(b.full).is_some() {
                log::info!("robot {id}: charged; reporting again to be taken back in");
            }
        }
        Ok(())
    }

    /// The battery's answer to step k (None: the robot works as usual). A working robot whose
    /// energy (the newest battery state less the most it can have drawn since) is at or below
    /// E_home(d) + E_reserve flies home; it answers from its poses alone (no patch needed), lands
    /// within the landing radius (zero commands: swarm_sim charges it), and sends no status while
    /// away, so the allocator loses it after `lost_after_s`. Charged, it holds still on the ground
    /// and reports the heartbeat until a plan takes it back.
    fn battery_answer(&mut self, k: u64, params: &ControllerParams) -> Option<Vec<ControllerOutput>> {
        let t = self.task.as_ref()?;
        let b = self.battery.as_mut()?;
        let base = b.base?;
        if self.excluded.is_none() {
            b.cycle.take_off();
        }
        let (&(p, _), pos) = (ring_get(&self.own, k)?, ring_get(&self.all, k)?);
        let dt = t.clock.dt_ns as f64 * 1e-9;
        let model = BatteryModel {
            cfg: b.cfg.clone(),
            flight: HomeFlight {
                approach_gain_per_s: params.approach_gain,
                max_speed_mps: params.cbf.max_speed_mps,
                dt_s: dt,
            },
        };
        let d = (p - base).norm();
        if b.cycle.mode() == Mode::Working {
            // The energy now at the least: the newest state less the most the robot can have
            // drawn since (hovering plus travel at the box's corner speed √2·v_max).
            let (e, s) = b.energy?;
            let since = k.saturating_sub(s) as f64 * dt;
            let worst = (model.cfg.hover_power_w
                + model.cfg.travel_energy_j_per_m * std::f64::consts::SQRT_2 * params.cbf.max_speed_mps)
                * since;
            b.cycle.check_return(&model, e - worst, d)?;
            log::info!("robot {}: battery at {:.0} J, {d:.1} m from its base: flying home to charge", self.id, e);
        }
        if self.answered.is_some_and(|(ak, _)| k <= ak) {
            return Some(Vec::new());
        }
        let landed = b.cycle.check_landing(&model, d).is_some();
        let u = match b.cycle.mode() {
            Mode::Returning => {
                let me = self.me();
                let others: Vec<Vec2> = (0..t.n).filter(|&i| i != me).map(|i| pos[i]).collect();
                home_control(p, base, t.task.radius, &others, params, &mut self.scratch).cbf.u
            }
            _ => {
                if landed {
                    log::info!("robot {}: landed at its base, charging", self.id);
                }
                v2(0.0, 0.0)
            }
        };
        let stamp = t.clock.stamp(k);
        self.out.commands += 1;
        self.out.last_step = Some(k);
        // Not on its coverage inputs: back at work, it waits for fresh ones without a stale event.
        self.stale = true;
        self.answered = Some((k, u));
        Some(vec![ControllerOutput::Cmd(twist_stamped(u, stamp))])
    }

    /// A restarted simulator: inputs of steps far below the last answered one that keep coming
    /// (the window's re-synchronisation) start a new run — inputs, the answered step and the
    /// solver counts are forgotten, so the new run is answered as a fresh controller would.
    fn follow_run(&mut self, k: u64) {
        let Some((ak, _)) = self.answered else { return };
        if let Verdict::Resync(to) = self.window.judge(ak + 1, k) {
            if to < ak {
                log::info!("robot {}: following a new run at step {to} (had answered step {ak})", self.id);
                self.own.clear();
                self.all.clear();
                self.patches.clear();
                self.answered = None;
                self.latest_pose_step = None;
                self.last_status = None;
                self.stale = false;
                self.stats_before = CbfStats::default();
                self.out.stats = CbfStats::default();
                self.out.resyncs += 1;
            }
        }
    }

    /// Robot N (1-based).
    pub fn robot(&self) -> u32 {
        self.id
    }

    /// Where its positions come from.
    pub fn pose_source(&self) -> PoseSource {
        self.pose_source
    }

    /// Whether the robot has its assignment.
    pub fn assigned(&self) -> bool {
        self.task.is_some()
    }

    /// The gains in force (the assignment's, with the operator's overrides).
    pub fn params(&self) -> Option<ControllerParams> {
        self.task.as_ref().map(|t| {
            let mut p = t.plan.clone();
            if let Some(g) = self.gains.approach_gain_per_s {
                p.approach_gain = g;
            }
            if let Some(g) = self.gains.barrier_gain {
                p.cbf.barrier_gain = g;
            }
            p
        })
    }

    /// A live gain set by the operator.
    pub fn set_gains(&mut self, gains: GainOverrides) {
        self.gains.approach_gain_per_s = gains.approach_gain_per_s.or(self.gains.approach_gain_per_s);
        self.gains.barrier_gain = gains.barrier_gain.or(self.gains.barrier_gain);
    }

    /// A validated assignment sample. Ok(Some) when it is this robot's and accepted; Ok(None)
    /// for another region's or a repeat; Err when it contradicts this robot's start facts (the
    /// robot must not fly on it: the shell stops the node with the reason).
    ///
    /// A newer plan version (adaptive re-allocation) replaces the task: the robot approaches its
    /// new region as in the paper. A complete newer version without this robot leaves the task as
    /// it is and makes the robot report a heartbeat status every [`HEARTBEAT`].
    pub fn on_assignment(&mut self, a: &RegionAssignment) -> Result<Option<Accepted>, AssignmentRefused> {
        let current = self.task.as_ref().map(|t| t.version);
        if current.is_some_and(|v| a.plan_version <= v) {
            return Ok(None);
        }
        let Some(task) = task_of(a, self.id) else {
            self.note_version(a);
            return Ok(None);
        };
        let plan = controller_params_of(a);
        let checks = [
            ("radius_m", self.facts.radius_m, task.radius),
            ("max_speed_mps", self.facts.max_speed_mps, plan.cbf.max_speed_mps),
            ("collision_distance_m", self.facts.collision_distance_m, plan.cbf.collision_distance_m),
        ];
        for (name, given, planned) in checks {
            if let Some(given) = given.filter(|g| *g != planned) {
                return Err(AssignmentRefused::FactDiffers {
                    robot: self.id,
                    name,
                    given,
                    region: a.region_index,
                    planned,
                });
            }
        }
        let battery = battery_of(a);
        if battery.is_some() && self.pose_source == PoseSource::Patch {
            return Err(AssignmentRefused::BatteryNeedsPoses { robot: self.id });
        }
        let clock = clock_of(a)?;
        let n = a.robot_count as usize;
        let mates: Vec<usize> = a
            .robot_ids
            .iter()
            .filter(|&&r| r != self.id && r >= 1 && (r as usize) <= n)
            .map(|&r| r as usize - 1)
            .collect();
        log::info!(
            "robot {}: region {} with teammates {:?}",
            self.id,
            a.region_index,
            mates.iter().map(|i| i + 1).collect::<Vec<_>>()
        );
        self.out.region = Some(a.region_index);
        if current.is_some() {
            log::info!("robot {}: plan version {}: now in region {}", self.id, a.plan_version, a.region_index);
            // The old region's patches are of no use any more.
            self.patches.clear();
            self.raster = None;
        }
        self.excluded = None;
        // Batteries as the plan has them: the first plan with batteries turns the return rule on.
        if let Some(cfg) = battery.filter(|_| self.battery.is_none()) {
            self.enable_battery(cfg);
        }
        if let Some(b) = self.battery.as_mut() {
            let at = a.robot_ids.iter().position(|&r| r == self.id);
            b.base = b.base.or(at.and_then(|k| a.robot_bases.get(k)).map(vec2));
            b.cycle.take_off();
        }
        self.versions.retain(|&v, _| v > a.plan_version);
        let accepted = Accepted {
            region: a.region_index,
            teammates: mates.iter().map(|&i| i as u32 + 1).collect(),
            params: plan.clone(),
            radius_m: task.radius,
        };
        self.task = Some(Task { version: a.plan_version, task, mates, n, clock, plan });
        Ok(Some(accepted))
    }

    /// Counts a sample of another region of a version newer than the task's.
    fn note_version(&mut self, a: &RegionAssignment) {
        let e = self.versions.entry(a.plan_version).or_insert_with(|| (a.region_count, Default::default()));
        if e.0 != a.region_count || e.1.len() > 4096 {
            return;
        }
        e.1.insert(a.region_index);
        if e.1.len() as u32 == e.0 && self.excluded.is_none_or(|v| v < a.plan_version) {
            log::warn!(
                "robot {}: plan version {} leaves this robot out; reporting a heartbeat until it is taken back",
                self.id,
                a.plan_version
            );
            self.excluded = Some(a.plan_version);
        }
        // Bounded: only the newest few versions are tracked.
        while self.versions.len() > 4 {
            self.versions.pop_first();
        }
    }

    /// The newest plan version that leaves this robot out, if that is the newest it saw.
    pub fn excluded(&self) -> Option<u32> {
        self.excluded
    }

    /// After an assignment: answer the newest pose if its inputs are already in.
    pub fn after_assignment(&mut self, now: Moment) -> Vec<ControllerOutput> {
        match self.latest_pose_step {
            Some(k) => self.try_answer(k, true, now),
            None => Vec::new(),
        }
    }

    fn me(&self) -> usize {
        self.id as usize - 1
    }

    /// The step of a stamp; None before the assignment (the step clock is not known yet: the
    /// sample is ignored, and the simulator re-sends a step until every robot has answered it).
    fn step_of(&self, stamp: &Time) -> Result<Option<u64>, Refusal> {
        let Some(t) = self.task.as_ref() else {
            log::debug!("robot {}: a sample before the assignment, ignored", self.id);
            return Ok(None);
        };
        t.clock.step(stamp).map(Some).ok_or(Refusal::NotAStep(*stamp))
    }

    fn saw_pose(&mut self, k: u64, p: Vec2, now: Moment) {
        self.last_pose_rx = Some(now);
        self.latest_pose_step = Some(self.latest_pose_step.map_or(k, |s| s.max(k)));
        ring_push(&mut self.own, k, (p, now));
    }

    /// `/robot_N/pose` (with [`PoseSource::Topic`]).
    pub fn on_pose(&mut self, p: &PoseStamped, now: Moment) -> Result<Vec<ControllerOutput>, Refusal> {
        if p.header.frame_id != FRAME {
            return Err(Refusal::Frame(p.header.frame_id.clone()));
        }
        let Some(k) = self.step_of(&p.header.stamp)? else { return Ok(Vec::new()) };
        self.follow_run(k);
        self.saw_pose(k, vec2(&p.pose.position), now);
        Ok(self.try_answer(k, true, now))
    }

    /// `/swarm/poses` (with [`PoseSource::Swarm`] or [`PoseSource::Topic`]).
    pub fn on_poses(&mut self, p: &PoseArray, now: Moment) -> Result<Vec<ControllerOutput>, Refusal> {
        if p.header.frame_id != FRAME {
            return Err(Refusal::Frame(p.header.frame_id.clone()));
        }
        let Some(k) = self.step_of(&p.header.stamp)? else { return Ok(Vec::new()) };
        self.follow_run(k);
        let n = self.task.as_ref().map_or(0, |t| t.n);
        if p.poses.len() != n {
            return Err(Refusal::PoseCount { got: p.poses.len(), expected: n });
        }
        let ps = positions(p);
        if self.pose_source == PoseSource::Swarm {
            self.saw_pose(k, ps[self.me()], now);
        }
        ring_push(&mut self.all, k, ps);
        Ok(self.try_answer(k, true, now))
    }

    /// `/robot_N/density_patch`.
    pub fn on_patch(&mut self, m: &DensityPatch, now: Moment) -> Result<Vec<ControllerOutput>, Refusal> {
        let Some(t) = self.task.as_ref() else {
            log::debug!("robot {}: a patch before the assignment, ignored", self.id);
            return Ok(Vec::new());
        };
        let n = t.n;
        let (g, p) = if m.robot_id != self.id {
            return Err(Refusal::NotMine { got: m.robot_id, me: self.id });
        } else if m.region_index as usize != t.task.region + 1 {
            return Err(Refusal::OtherRegion { got: m.region_index, mine: t.task.region + 1 });
        } else if m.header.frame_id != FRAME {
            return Err(Refusal::Frame(m.header.frame_id.clone()));
        } else if self.pose_source == PoseSource::Patch && m.robot_positions.len() != n {
            return Err(Refusal::RobotPositions { got: m.robot_positions.len(), expected: n });
        } else {
            patch_from_msg(m)?
        };
        self.last_patch_rx = Some(now);
        let k = m.step;
        if self.pose_source == PoseSource::Patch {
            self.follow_run(k);
        }
        if self.pose_source == PoseSource::Patch {
            let ps: Vec<Vec2> = m.robot_positions.iter().map(vec2).collect();
            self.saw_pose(k, ps[self.me()], now);
            ring_push(&mut self.all, k, ps);
        }
        ring_push(&mut self.patches, k, (g, p, now));
        Ok(match self.sync {
            SyncPolicy::Step => self.try_answer(k, true, now),
            // The newest pose may have waited for a first (or fresh) patch.
            SyncPolicy::Latest => match self.latest_pose_step {
                Some(s) => self.try_answer(s, false, now),
                None => Vec::new(),
            },
        })
    }

    /// The staleness check (the shell calls it a few times per `stale_after`).
    pub fn on_tick(&mut self, now: Moment) -> Vec<ControllerOutput> {
        let battery_mode = self.battery_mode();
        if matches!(battery_mode, Some(Mode::Returning | Mode::Charging)) {
            // Away: silent (the allocator loses it), and it needs no patch.
            return Vec::new();
        }
        if self.excluded.is_some() && self.last_heartbeat.is_none_or(|h| now.saturating_duration_since(h) >= HEARTBEAT)
        {
            self.last_heartbeat = Some(now);
            let k = self.answered.map(|(k, _)| k).max(self.latest_pose_step).unwrap_or(0);
            let stamp = self.task.as_ref().map_or(Time::ZERO, |t| t.clock.stamp(k));
            let mut outs = Vec::new();
            if !self.stale && self.task.is_some() {
                // Its region's patches stop: hold still until taken back in.
                self.stale = true;
                outs.push(ControllerOutput::Cmd(twist_stamped(v2(0.0, 0.0), stamp)));
            }
            outs.push(ControllerOutput::Status(self.status_msg(k, stamp, false, 0.0, 0.0)));
            return outs;
        }
        if battery_mode == Some(Mode::Ready) {
            // Charged, on the ground until a plan takes it back: no patch is expected.
            return Vec::new();
        }
        let (Some(first), false) = (self.last_pose_rx.or(self.last_patch_rx), self.stale) else { return Vec::new() };
        let pose_age = now.saturating_duration_since(self.last_pose_rx.unwrap_or(first));
        let patch_age = now.saturating_duration_since(self.last_patch_rx.unwrap_or(first));
        let what = if pose_age > self.stale_after {
            ("own pose", pose_age)
        } else if patch_age > self.stale_after {
            ("density patch", patch_age)
        } else {
            return Vec::new();
        };
        self.stale = true;
        self.out.stale_events += 1;
        let clock = self.task.as_ref().map(|t| t.clock);
        // The newest step answered or seen: the simulator applies a zero command for the step it
        // last applied as a hold, so the robot stops at once.
        let k = self.answered.map(|(k, _)| k).max(self.latest_pose_step).unwrap_or(0);
        let stamp = clock.map_or(Time::ZERO, |c| c.stamp(k));
        log::warn!(
            "robot {}: stale input: last {} {} ms ago (> {} ms): commanding zero velocity",
            self.id,
            what.0,
            what.1.as_millis(),
            self.stale_after.as_millis()
        );
        vec![
            ControllerOutput::Cmd(twist_stamped(v2(0.0, 0.0), stamp)),
            ControllerOutput::Status(self.status_msg(k, stamp, false, 0.0, what.1.as_secs_f64())),
        ]
    }

    fn patch_of(&self, k: u64, now: Moment) -> Option<&(RasterGeom, Patch, Moment)> {
        patch_for(&self.patches, self.sync, self.stale_after, k, now)
    }

    /// Answers step `k` if its inputs are in (`may_replay`: a step already answered is answered
    /// again, as a re-sent step at start-up or at the end of a run).
    fn try_answer(&mut self, k: u64, may_replay: bool, now: Moment) -> Vec<ControllerOutput> {
        let Some(params) = self.params() else { return Vec::new() };
        if let Some(outs) = self.battery_answer(k, &params) {
            return outs;
        }
        let Some(t) = self.task.as_ref() else { return Vec::new() };
        let clock = t.clock;
        if let Some((ak, u)) = self.answered {
            if k == ak && may_replay && self.patch_of(k, now).is_some() && ring_get(&self.own, k).is_some() {
                self.out.replays += 1;
                let stamp = clock.stamp(k);
                let inside = self.last_status.is_some_and(|s| s.2);
                let st = self.status_msg(k, stamp, inside, 0.0, 0.0);
                return vec![ControllerOutput::Cmd(twist_stamped(u, stamp)), ControllerOutput::Status(st)];
            }
            if k <= ak {
                return Vec::new();
            }
        }
        let (Some(&(p, pose_rx)), Some(pos), Some((g, patch, patch_rx))) = (
            ring_get(&self.own, k),
            ring_get(&self.all, k),
            patch_for(&self.patches, self.sync, self.stale_after, k, now),
        ) else {
            return Vec::new();
        };
        let (g, patch_rx) = (*g, *patch_rx);
        let me = self.me();
        let teammates: Vec<Vec2> = t.mates.iter().map(|&i| pos[i]).collect();
        let others: Vec<Vec2> = (0..t.n).filter(|&i| i != me).map(|i| pos[i]).collect();
        // The row-span table of this region's raster, rebuilt only when the geometry changes.
        if self.raster.as_ref().is_none_or(|r| r.geom != g || r.hull != t.task.hull) {
            self.raster = Some(RegionRaster::new(g, t.task.hull.clone()));
        }
        let rr = self.raster.as_ref().expect("just built");
        let inp = ControlInputs { position: p, teammates: &teammates, others: &others, patch, raster: rr };
        let o = control(&t.task, &params, &inp, &mut self.scratch);
        self.stats_before = self.out.stats.clone();
        self.out.stats.record(&o.cbf);
        self.out.commands += 1;
        self.out.last_step = Some(k);
        self.stale = false;
        let stamp = clock.stamp(k);
        let mut outs = vec![ControllerOutput::Cmd(twist_stamped(o.cbf.u, stamp))];
        // A change of the event counters (or inside_region) is sent at once, so the latest status
        // always carries the current fallback and stale counts; otherwise every `status_every`.
        let counters = (self.out.stats.fallbacks, self.out.stale_events, o.inside);
        if k.is_multiple_of(self.status_every) || self.last_status != Some(counters) {
            let age = now.saturating_duration_since(patch_rx.min(pose_rx)).as_secs_f64();
            outs.push(ControllerOutput::Status(self.status_msg(k, stamp, o.inside, o.integrals.mass, age)));
            self.last_status = Some(counters);
        }
        self.answered = Some((k, o.cbf.u));
        outs
    }

    /// A status of step k: the safety-filter counts over the steps before k (so the status of
    /// the step after the last applied one holds exactly the run's counts).
    fn status_msg(&self, k: u64, stamp: Time, inside: bool, mass: f64, age: f64) -> ControllerStatus {
        let s = if self.answered.is_some_and(|(a, _)| a == k) || self.out.last_step == Some(k) {
            &self.stats_before
        } else {
            &self.out.stats
        };
        ControllerStatus {
            header: Header::new(stamp, FRAME),
            robot_id: self.id,
            step: k,
            inside_region: inside,
            mass: if mass.is_finite() { mass } else { 0.0 },
            qp_solves: s.solves,
            qp_fallbacks: s.fallbacks,
            stale_events: self.out.stale_events,
            input_age_s: age.max(0.0),
            qp_clamped: s.clamped,
            qp_solved: s.solved,
            qp_almost_solved: s.almost_solved,
            qp_binding_rows_total: s.binding_rows_total,
            qp_max_iterations: s.max_iterations,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assignment::assignment_messages;
    use crate::conv::{pose_array, velocity};
    use crate::density_server::DensityCore;
    use crate::driver::Refused;
    use crate::window::StepWindow;
    use coverage_core::config::Config;
    use coverage_core::experiment::{allocate_start, build_world};
    use coverage_core::layer1::Layer1Plan;

    fn setup() -> (Config, coverage_core::experiment::PreparedScenario, Layer1Plan) {
        crate::test_support::paper(3, 0)
    }

    fn core(id: u32, stale: Duration) -> ControllerCore {
        ControllerCore::new(
            id,
            PoseSource::Patch,
            SyncPolicy::Step,
            50,
            stale,
            HardwareFacts::default(),
            GainOverrides::default(),
        )
    }

    fn cmds(outs: &[ControllerOutput]) -> Vec<&TwistStamped> {
        outs.iter().filter_map(|o| if let ControllerOutput::Cmd(c) = o { Some(c) } else { None }).collect()
    }

    fn statuses(outs: &[ControllerOutput]) -> Vec<&ControllerStatus> {
        outs.iter().filter_map(|o| if let ControllerOutput::Status(s) = o { Some(s) } else { None }).collect()
    }

    #[test]
    fn commands_equal_the_headless_world_and_counts_follow() {
        let (config, sc, plan) = setup();
        let (bases, a) = allocate_start(&config, &sc, 3, 0);
        let mut w = build_world(&config, &sc, 3, &bases, &a);
        let msgs = assignment_messages(&plan, Time::ZERO);
        let mut servers: Vec<DensityCore> = (1..=3).map(|j| DensityCore::new(j, StepWindow::default())).collect();
        let mut ctls: Vec<ControllerCore> = (1..=6).map(|i| core(i, Duration::from_secs(60))).collect();
        for m in &msgs {
            for s in &mut servers {
                s.on_assignment(m).unwrap();
            }
            for c in &mut ctls {
                c.on_assignment(m).unwrap();
            }
        }
        let clock = StepClock::new(plan.dt_s).unwrap();
        let now = Moment::ZERO;
        for k in 0..40u64 {
            let poses = pose_array(w.positions(), clock.stamp(k));
            let mut us = [None; 6];
            for s in &mut servers {
                for (id, patch) in s.on_poses(poses.clone()).unwrap().unwrap().patches {
                    let outs = ctls[id as usize - 1].on_patch(&patch, now).unwrap();
                    us[id as usize - 1] = cmds(&outs).first().map(|c| velocity(c));
                }
            }
            let reference = w.step().to_vec();
            for (i, u) in us.iter().enumerate() {
                assert_eq!(*u, Some(reference[i].cbf.u), "robot {} step {k}", i + 1);
            }
        }
        for (i, c) in ctls.iter().enumerate() {
            assert_eq!(c.out.stats, w.cbf_stats()[i], "robot {}", i + 1);
        }
    }

    #[test]
    fn a_replayed_step_is_answered_again_with_the_counts_before_it() {
        let (_, _, plan) = setup();
        let msgs = assignment_messages(&plan, Time::ZERO);
        let mut server = DensityCore::new(1, StepWindow::default());
        server.on_assignment(&msgs[0]).unwrap();
        let id = msgs[0].robot_ids[0];
        let mut c = core(id, Duration::from_secs(60));
        for m in &msgs {
            c.on_assignment(m).unwrap();
        }
        let clock = StepClock::new(plan.dt_s).unwrap();
        let now = Moment::ZERO;
        let poses = pose_array(&plan.bases, clock.stamp(0));
        let patch = server.on_poses(poses.clone()).unwrap().unwrap().patches[0].1.clone();
        let first = c.on_patch(&patch, now).unwrap();
        assert_eq!(cmds(&first).len(), 1);
        let again = c.on_patch(&patch, now).unwrap();
        assert_eq!(cmds(&again), cmds(&first), "the same command again");
        let st = statuses(&again);
        assert_eq!(st.len(), 1, "a replay reports the counts");
        assert_eq!((st[0].step, st[0].qp_solves), (0, 0), "over the steps before step 0");
        assert_eq!(c.out.commands, 1);
        assert_eq!(c.out.replays, 1);
    }

    /// Real-time start-up over a lossy link: the simulator re-sends step 0 until every robot has
    /// answered it, so a robot whose first patch came long before its first poses (a lost
    /// datagram) must answer once a re-sent patch is fresh, not wait forever on the first one's
    /// age.
    #[test]
    fn latest_answers_a_resent_step_whose_first_patch_is_older_than_the_staleness_limit() {
        let (_, _, plan) = setup();
        let msgs = assignment_messages(&plan, Time::ZERO);
        let mut server = DensityCore::new(1, StepWindow::default());
        server.on_assignment(&msgs[0]).unwrap();
        let id = msgs[0].robot_ids[0];
        let stale = Duration::from_millis(500);
        let mut c = ControllerCore::new(
            id,
            PoseSource::Swarm,
            SyncPolicy::Latest,
            50,
            stale,
            HardwareFacts::default(),
            GainOverrides::default(),
        );
        for m in &msgs {
            c.on_assignment(m).unwrap();
        }
        let clock = StepClock::new(plan.dt_s).unwrap();
        let poses = pose_array(&plan.bases, clock.stamp(0));
        let patch = server.on_poses(poses.clone()).unwrap().unwrap().patches[0].1.clone();
        let t0 = Moment::ZERO;
        assert!(cmds(&c.on_patch(&patch, t0).unwrap()).is_empty(), "no poses yet");
        // Step 0 re-sent: its patch again 550 ms later, the poses at last 600 ms after the first.
        assert!(cmds(&c.on_patch(&patch, t0 + Duration::from_millis(550)).unwrap()).is_empty(), "no poses yet");
        let outs = c.on_poses(&poses, t0 + Duration::from_millis(600)).unwrap();
        assert_eq!(cmds(&outs).len(), 1, "step 0 answered with the re-sent, fresh patch");
    }

    #[test]
    fn stale_inputs_command_zero_once_for_the_newest_step_then_rearm() {
        let (_, _, plan) = setup();
        let msgs = assignment_messages(&plan, Time::ZERO);
        let mut server = DensityCore::new(1, StepWindow::default());
        server.on_assignment(&msgs[0]).unwrap();
        let id = msgs[0].robot_ids[0];
        let mut c = core(id, Duration::from_millis(500));
        c.on_assignment(&msgs[0]).unwrap();
        let clock = StepClock::new(plan.dt_s).unwrap();
        let t0 = Moment::ZERO;
        for k in 0..3 {
            let p = server.on_poses(pose_array(&plan.bases, clock.stamp(k))).unwrap().unwrap().patches[0].1.clone();
            assert_eq!(cmds(&c.on_patch(&p, t0).unwrap()).len(), 1);
        }
        assert!(c.on_tick(t0 + Duration::from_millis(400)).is_empty(), "not stale yet");
        let outs = c.on_tick(t0 + Duration::from_millis(600));
        let zero = cmds(&outs);
        assert_eq!(zero.len(), 1);
        assert_eq!(velocity(zero[0]), v2(0.0, 0.0));
        assert_eq!(clock.step(&zero[0].header.stamp), Some(2), "stamped with the step last answered");
        assert!(c.on_tick(t0 + Duration::from_millis(900)).is_empty(), "once");
        assert_eq!(c.out.stale_events, 1);
        // Fresh inputs re-arm it.
        let p = server.on_poses(pose_array(&plan.bases, clock.stamp(3))).unwrap().unwrap().patches[0].1.clone();
        let t1 = t0 + Duration::from_secs(1);
        assert_eq!(cmds(&c.on_patch(&p, t1).unwrap()).len(), 1);
        assert_eq!(cmds(&c.on_tick(t1 + Duration::from_millis(600))).len(), 1);
        assert_eq!(c.out.stale_events, 2);
    }

    #[test]
    fn a_restarted_simulator_is_followed_after_the_window_resyncs() {
        let (_, _, plan) = setup();
        let msgs = assignment_messages(&plan, Time::ZERO);
        let id = msgs[0].robot_ids[0];
        let mut c = core(id, Duration::from_secs(60));
        c.on_assignment(&msgs[0]).unwrap();
        let clock = StepClock::new(plan.dt_s).unwrap();
        let now = Moment::ZERO;
        let run = |steps: std::ops::Range<u64>, c: &mut ControllerCore| {
            let mut server = DensityCore::new(1, StepWindow::default());
            server.on_assignment(&msgs[0]).unwrap();
            steps
                .map(|k| {
                    let p =
                        server.on_poses(pose_array(&plan.bases, clock.stamp(k))).unwrap().unwrap().patches[0].1.clone();
                    cmds(&c.on_patch(&p, now).unwrap()).len()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(0..30, &mut c), vec![1; 30]);
        // A new run from step 0, its step 0 re-sent: ignored until the window follows it.
        let mut fresh = DensityCore::new(1, StepWindow::default());
        fresh.on_assignment(&msgs[0]).unwrap();
        let p0 = fresh.on_poses(pose_array(&plan.bases, clock.stamp(0))).unwrap().unwrap().patches[0].1.clone();
        let answers: Vec<usize> =
            (0..crate::window::DEFAULT_RESYNC_AFTER).map(|_| cmds(&c.on_patch(&p0, now).unwrap()).len()).collect();
        assert_eq!(answers.iter().sum::<usize>(), 1, "answered once, at the resync: {answers:?}");
        assert_eq!(*answers.last().unwrap(), 1);
        assert_eq!(c.out.resyncs, 1);
        assert_eq!(c.out.stats.solves, 1, "the new run's counts start afresh");
    }

    #[test]
    fn an_assignment_that_contradicts_the_robot_is_refused_by_name() {
        let (_, _, plan) = setup();
        let msgs = assignment_messages(&plan, Time::ZERO);
        let id = msgs[1].robot_ids[0];
        let facts = HardwareFacts { radius_m: Some(9.0), ..HardwareFacts::default() };
        let mut c = ControllerCore::new(
            id,
            PoseSource::Patch,
            SyncPolicy::Step,
            50,
            Duration::from_secs(1),
            facts,
            GainOverrides::default(),
        );
        assert_eq!(c.on_assignment(&msgs[0]).unwrap(), None, "another region's");
        let e = c.on_assignment(&msgs[1]).unwrap_err();
        assert!(e.to_string().contains("radius_m = 9") && e.to_string().contains("region 2"), "{e}");
        // Matching facts are accepted; operator gains win over the assignment's.
        let facts = HardwareFacts { radius_m: Some(plan.radii[id as usize - 1]), ..HardwareFacts::default() };
        let gains = GainOverrides { approach_gain_per_s: Some(0.5), barrier_gain: None };
        let mut c =
            ControllerCore::new(id, PoseSource::Patch, SyncPolicy::Step, 50, Duration::from_secs(1), facts, gains);
        assert!(c.on_assignment(&msgs[1]).unwrap().is_some());
        let p = c.params().unwrap();
        assert_eq!((p.approach_gain, p.cbf.barrier_gain), (0.5, plan.control.cbf.barrier_gain));
    }

    #[test]
    fn patches_for_another_robot_region_or_frame_are_refused() {
        let (_, _, plan) = setup();
        let msgs = assignment_messages(&plan, Time::ZERO);
        let mut server = DensityCore::new(1, StepWindow::default());
        server.on_assignment(&msgs[0]).unwrap();
        let id = msgs[0].robot_ids[0];
        let mut c = core(id, Duration::from_secs(1));
        c.on_assignment(&msgs[0]).unwrap();
        let clock = StepClock::new(plan.dt_s).unwrap();
        let good = server.on_poses(pose_array(&plan.bases, clock.stamp(0))).unwrap().unwrap().patches[0].1.clone();
        let now = Moment::ZERO;
        let mut other = good.clone();
        other.robot_id = id + 1;
        assert_eq!(c.on_patch(&other, now).unwrap_err().kind(), crate::inbox::DropKind::Invalid);
        let mut wrong_region = good.clone();
        wrong_region.region_index = 2;
        assert!(c.on_patch(&wrong_region, now).unwrap_err().to_string().contains("region_index 2"));
        let mut mars = good.clone();
        mars.header.frame_id = "map_of_mars".into();
        assert!(c.on_patch(&mars, now).unwrap_err().to_string().contains("map_of_mars"));
        assert_eq!(cmds(&c.on_patch(&good, now).unwrap()).len(), 1);
    }

    fn battery(pct: f32, status: u8, k: u64, clock: StepClock) -> BatteryState {
        BatteryState {
            header: Header::new(clock.stamp(k), "robot_1"),
            percentage: pct,
            power_supply_status: status,
            present: true,
            ..Default::default()
        }
    }

    #[test]
    fn a_low_battery_sends_the_robot_home_silently_lands_it_and_a_full_one_brings_it_back() {
        let (_, _, mut plan) = setup();
        let new = |source| {
            ControllerCore::new(
                1,
                source,
                SyncPolicy::Latest,
                1,
                Duration::from_secs(60),
                HardwareFacts::default(),
                GainOverrides::default(),
            )
        };
        // A plan without batteries leaves the return rule off.
        let mut c = new(PoseSource::Swarm);
        for m in &assignment_messages(&plan, Time::ZERO) {
            c.on_assignment(m).unwrap();
        }
        assert_eq!(c.battery_mode(), None);
        // The batteries come in the assignment (the controller reads no config).
        plan.battery = Some(BatteryConfig { enabled: true, ..Default::default() });
        let msgs = assignment_messages(&plan, Time::ZERO);
        // On patch positions a robot could not fly home: it refuses the plan.
        let mut p = new(PoseSource::Patch);
        let mine = &msgs[plan.region_of_robot[0]];
        assert_eq!(p.on_assignment(mine), Err(AssignmentRefused::BatteryNeedsPoses { robot: 1 }));
        let mut c = new(PoseSource::Swarm);
        for m in &msgs {
            c.on_assignment(m).unwrap();
        }
        assert_eq!(c.battery_mode(), Some(Mode::Working));
        let clock = StepClock::new(plan.dt_s).unwrap();
        let base = plan.bases[0];
        let mut pos = plan.bases.clone();
        pos[0] = base + v2(3.0, 4.0); // 5 m from its base
        let now = Moment::ZERO;
        // Full: no patch yet, so no command (the coverage path needs one).
        c.on_battery(&battery(1.0, BatteryState::POWER_SUPPLY_STATUS_DISCHARGING, 0, clock)).unwrap();
        assert!(c.on_poses(&pose_array(&pos, clock.stamp(1)), now).unwrap().is_empty());
        assert_eq!(c.battery_mode(), Some(Mode::Working));
        // 5 % (360 J) is below E_home(5 m) + 720 J: home along the line, at v_max, no status.
        c.on_battery(&battery(0.05, BatteryState::POWER_SUPPLY_STATUS_DISCHARGING, 2, clock)).unwrap();
        let outs = c.on_poses(&pose_array(&pos, clock.stamp(2)), now).unwrap();
        assert_eq!(c.battery_mode(), Some(Mode::Returning));
        assert!(statuses(&outs).is_empty(), "silent while away");
        let u = velocity(cmds(&outs)[0]);
        assert!((u - v2(-0.6, -0.8)).norm() < 1e-9, "{u:?}");
        assert!(c.on_tick(now + Duration::from_secs(120)).is_empty(), "no stale zero, no heartbeat while away");
        // Within the landing radius: zero, charging.
        pos[0] = base + v2(0.03, 0.0);
        let outs = c.on_poses(&pose_array(&pos, clock.stamp(3)), now).unwrap();
        assert_eq!(velocity(cmds(&outs)[0]), v2(0.0, 0.0));
        assert_eq!(c.battery_mode(), Some(Mode::Charging));
        // Left out by the allocator meanwhile; full: ready, the heartbeat resumes.
        let mut out = plan.clone();
        out.version = 2;
        out.region_of_robot[0] = coverage_core::adaptive::UNASSIGNED;
        for m in &assignment_messages(&out, Time::ZERO) {
            c.on_assignment(m).unwrap();
        }
        assert_eq!(c.excluded(), Some(2));
        assert!(c.on_tick(now + Duration::from_secs(150)).is_empty(), "no heartbeat while charging");
        c.on_battery(&battery(1.0, BatteryState::POWER_SUPPLY_STATUS_FULL, 500, clock)).unwrap();
        assert_eq!(c.battery_mode(), Some(Mode::Ready));
        let hb = c.on_tick(now + Duration::from_secs(200));
        assert_eq!(statuses(&hb).len(), 1, "heartbeat: the allocator may take it back");
        // Taken back: working again.
        let mut back = plan.clone();
        back.version = 3;
        c.on_assignment(&assignment_messages(&back, Time::ZERO)[plan.region_of_robot[0]]).unwrap();
        assert_eq!(c.battery_mode(), Some(Mode::Working));
    }

    #[test]
    fn a_newer_plan_version_moves_the_robot_and_one_without_it_makes_it_report_a_heartbeat() {
        let (config, sc, plan) = setup();
        let msgs = assignment_messages(&plan, Time::ZERO);
        let mut c = core(1, Duration::from_secs(60));
        for m in &msgs {
            c.on_assignment(m).unwrap();
        }
        let r1 = c.out.region.unwrap();
        // A version where robot 1 is in another region.
        let mut v2 = plan.clone();
        v2.version = 2;
        let other = (plan.region_of_robot[0] + 1) % plan.l();
        v2.region_of_robot[0] = other;
        let m2 = assignment_messages(&v2, Time::ZERO);
        let acc = c.on_assignment(&m2[other]).unwrap().expect("taken");
        assert_eq!(acc.region as usize, other + 1);
        assert_ne!(acc.region, r1);
        assert_eq!(c.on_assignment(&msgs[plan.region_of_robot[0]]).unwrap(), None, "older version ignored");
        assert!(c.on_tick(Moment::ZERO).is_empty(), "no heartbeat while in the plan");
        // A version 3 without robot 1: once all its regions are seen, a heartbeat every second.
        let mut v3 = plan.clone();
        v3.version = 3;
        v3.region_of_robot[0] = coverage_core::adaptive::UNASSIGNED;
        let m3 = assignment_messages(&v3, Time::ZERO);
        for m in &m3[..m3.len() - 1] {
            c.on_assignment(m).unwrap();
        }
        assert_eq!(c.excluded(), None, "not yet complete");
        c.on_assignment(m3.last().unwrap()).unwrap();
        assert_eq!(c.excluded(), Some(3));
        let t = Moment::ZERO;
        let outs = c.on_tick(t);
        assert_eq!(cmds(&outs).len(), 1, "holds still");
        assert_eq!(statuses(&outs).len(), 1);
        assert_eq!(statuses(&outs)[0].robot_id, 1);
        assert!(c.on_tick(t + Duration::from_millis(500)).is_empty());
        assert_eq!(statuses(&c.on_tick(t + HEARTBEAT)).len(), 1);
        // Taken back in by version 4.
        let mut v4 = plan.clone();
        v4.version = 4;
        let m4 = assignment_messages(&v4, Time::ZERO);
        assert!(c.on_assignment(&m4[plan.region_of_robot[0]]).unwrap().is_some());
        assert_eq!(c.excluded(), None);
        assert!(c.on_tick(t + 3 * HEARTBEAT).is_empty());
        let _ = (config, sc);
    }
}
