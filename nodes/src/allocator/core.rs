//! The allocator's online part without I/O (adaptive re-allocation, `adaptive.reallocation`):
//! controller statuses and `/swarm/poses` in, new plan versions out; wall time is passed in.
//!
//! A robot is heard whenever a status of its controller arrives (every `--status-every` steps,
//! on every change of its counters, and as a heartbeat every second while it is left out of
//! the allocation). [`Reallocator`] applies the documented hysteresis and re-runs layer 1 on
//! the robots heard, from their latest positions on `/swarm/poses` (their bases until the
//! first poses arrive).
//!
//! A targets map on `/swarm/targets` ([`AllocatorCore::on_map`], with or without
//! `adaptive.reallocation`) replaces the targeted grids: checked by [`targets_of_map`], then
//! [`Reallocator::retarget`] (the function the headless runner calls) makes the next version.

use crate::conv::{index_of, positions, targets_of_map, FRAME};
use crate::plan::Plan;
use crate::refusal::Refusal;
use crate::time::{Every, Moment};
use coverage_core::adaptive::{Layer1Inputs, Reallocator, TargetsError};
use coverage_core::geom::{Field, Vec2};
use coverage_core::layer1::Layer1Plan;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, RegionAssignment};
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_msgs::nav_msgs::OccupancyGrid;
use std::time::Duration;

/// One received sample of the allocator.
pub enum AllocatorInput {
    Status(ControllerStatus),
    Poses(PoseArray),
    Map(OccupancyGrid),
    /// The backend's `/swarm/operator_state` (robots going home or out of service).
    OperatorState(coverage_msgs::diagnostic_msgs::DiagnosticArray),
}

/// What the allocator published.
#[derive(Clone, Debug)]
pub struct AllocatorOutcome {
    /// The samples of the newest version.
    pub assignments: Vec<RegionAssignment>,
    /// The online part's counters.
    pub counters: AllocatorCounters,
    /// Targets maps dropped (undecodable or refused; each warned about, rate-limited).
    pub maps_dropped: u64,
}

/// How often membership (and a held map) is checked.
pub const TICK: Duration = Duration::from_millis(100);

/// Counters of the allocator's online part.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AllocatorCounters {
    pub statuses: u64,
    pub poses: u64,
    /// Plan versions published after the first (membership changes and new maps).
    pub reallocations: u64,
    /// Targets maps taken (each made a new version).
    pub maps: u64,
    /// Targets maps equal to the current targets (nothing to do).
    pub maps_unchanged: u64,
    /// Targets maps that came sooner than `min_interval_s` after the last map taken: held, the
    /// newest replacing an older one, and taken once the interval is over.
    pub maps_deferred: u64,
}

/// A plan version to publish and why it was made (the head of its log line,
/// [`super::report::version_line`]).
#[derive(Clone, Debug, PartialEq)]
pub struct NewVersion {
    pub plan: Layer1Plan,
    pub why: String,
}

/// What a targets map did ([`AllocatorCore::map_outcome`]).
#[derive(Clone, Debug, PartialEq)]
pub enum MapOutcome {
    /// Taken: the next plan version.
    Taken(Box<NewVersion>),
    /// Sooner than `min_interval_s` after the last map taken: held for a later tick.
    Held,
    /// The current targets again.
    Unchanged,
}

impl MapOutcome {
    /// The new version, if the map made one; otherwise [`MapOutcome::note`] is logged (debug).
    pub fn version(self) -> Option<NewVersion> {
        match self {
            MapOutcome::Taken(v) => Some(*v),
            other => {
                log::debug!("{}: {}", crate::topics::TARGETS, other.note());
                None
            }
        }
    }

    /// What the map did, for the debug line of a map that made no version.
    pub fn note(&self) -> &'static str {
        match self {
            MapOutcome::Taken(_) => "taken",
            MapOutcome::Held => "a map sooner than min_interval_s after the last one taken; held",
            MapOutcome::Unchanged => "the current targets again; nothing changes",
        }
    }
}

pub struct AllocatorCore {
    re: Reallocator,
    field: Field,
    t0: Moment,
    positions: Vec<Vec2>,
    /// Least time between two plans made from maps (`adaptive.reallocation.min_interval_s`), so a
    /// publisher flooding distinct maps cannot keep layer 1 re-planning.
    map_interval_s: f64,
    last_map_t: Option<f64>,
    pending_map: Option<Vec<coverage_core::geom::GridCell>>,
    /// Robots the backend's operator state says leave the mission (0-based): taken out of the
    /// plan at once, their statuses not heard while they are listed.
    leaving: Vec<bool>,
    /// The periodic check ([`TICK`]).
    ticker: Every,
    pub counters: AllocatorCounters,
}

impl AllocatorCore {
    /// From the node's plan (version 1), at wall time `now`.
    pub fn new(plan: &Plan, now: Moment) -> AllocatorCore {
        let s = &plan.selection;
        let c = &s.config;
        let layer1 = plan.layer1();
        let inputs = Layer1Inputs {
            field: c.field(),
            targets: plan.prepared.targets.clone(),
            kmeans_seed: c.allocation.kmeans_seed,
            maco: c.allocation.maco.clone(),
            regions: s.regions,
        };
        let models = plan.prepared.partitions[&s.regions].models.clone();
        let positions = layer1.bases.clone();
        let re = Reallocator::new(inputs, layer1, models, &c.adaptive.reallocation, 0.0);
        AllocatorCore {
            re,
            field: c.field(),
            t0: now,
            positions,
            map_interval_s: c.adaptive.reallocation.min_interval_s,
            last_map_t: None,
            pending_map: None,
            leaving: vec![false; s.robots],
            ticker: Every::starting(now, TICK),
            counters: AllocatorCounters::default(),
        }
    }

    fn secs(&self, now: Moment) -> f64 {
        now.saturating_duration_since(self.t0).as_secs_f64()
    }

    /// The current plan.
    pub fn plan(&self) -> &Layer1Plan {
        self.re.plan()
    }

    /// Which robots are members now.
    pub fn members(&self) -> &[bool] {
        self.re.liveness().members()
    }

    /// One sample (a controller status, poses, the operator state, a targets map): the plan
    /// version it made, if any.
    pub fn on_input(&mut self, input: AllocatorInput, now: Moment) -> Result<Option<NewVersion>, Refusal> {
        match input {
            AllocatorInput::Status(s) => self.on_status(&s, now).map(|()| None),
            AllocatorInput::Poses(p) => self.on_poses(&p).map(|()| None),
            AllocatorInput::OperatorState(m) => self.on_operator_state(&m).map(|()| None),
            AllocatorInput::Map(m) => Ok(self.map_outcome(&m, now)?.version()),
        }
    }

    /// When the periodic check is due next.
    pub fn next_wake(&self) -> Moment {
        self.ticker.next()
    }

    /// A wake-up at `now`: the periodic check ([`AllocatorCore::tick`]) if it is due.
    pub fn on_wake(&mut self, now: Moment) -> Option<NewVersion> {
        self.ticker.fire(now).then(|| self.tick(now)).flatten()
    }

    /// A validated controller status.
    pub fn on_status(&mut self, s: &ControllerStatus, now: Moment) -> Result<(), Refusal> {
        let n = self.positions.len();
        let Some(i) = index_of(s.robot_id).filter(|&i| i < n) else {
            return Err(Refusal::RobotId { id: s.robot_id, n });
        };
        self.counters.statuses += 1;
        if self.leaving[i] {
            return Ok(());
        }
        let t = self.secs(now);
        self.re.heard(i, t);
        Ok(())
    }

    /// The backend's operator state (`/swarm/operator_state`): a robot going home or out of
    /// service leaves the plan at once (the next tick after `min_interval_s` re-allocates
    /// without it), and is not heard while it is listed.
    pub fn on_operator_state(&mut self, m: &coverage_msgs::diagnostic_msgs::DiagnosticArray) -> Result<(), Refusal> {
        let n = self.leaving.len();
        let listed = crate::operator::leaving_of_msg(m, n)?;
        for i in 0..n {
            let now_listed = listed.contains(&(i + 1));
            if now_listed && !self.leaving[i] {
                log::warn!("robot {}: leaves the mission (operator state): re-allocating without it", i + 1);
                self.re.leave(i);
            }
            self.leaving[i] = now_listed;
        }
        Ok(())
    }

    /// A validated `/swarm/poses` sample: the robots' latest positions.
    pub fn on_poses(&mut self, p: &PoseArray) -> Result<(), Refusal> {
        let n = self.positions.len();
        if p.poses.len() != n {
            return Err(Refusal::PoseCount { got: p.poses.len(), expected: n });
        }
        if p.header.frame_id != FRAME {
            return Err(Refusal::Frame(p.header.frame_id.clone()));
        }
        self.positions = positions(p);
        self.counters.poses += 1;
        Ok(())
    }

    /// A targets map: the next plan version for its targeted grids, or None when they are the
    /// current ones (a map repeated by `ros2 topic pub` changes nothing). A bad map is an error
    /// naming what is wrong, and changes nothing.
    pub fn on_map(&mut self, m: &OccupancyGrid, now: Moment) -> Result<Option<Layer1Plan>, Refusal> {
        let targets = targets_of_map(m, &self.field)?;
        let sorted = coverage_core::adaptive::normalise_targets(&self.field, &targets)?;
        let mut current = self.re.targets().to_vec();
        current.sort_by_key(|g| (g.iy, g.ix));
        if sorted == current {
            // The newest map wins: one back to the current targets cancels a held one.
            self.pending_map = None;
            self.counters.maps_unchanged += 1;
            return Ok(None);
        }
        let t = self.secs(now);
        if self.last_map_t.is_some_and(|last| t - last < self.map_interval_s) {
            self.pending_map = Some(targets);
            self.counters.maps_deferred += 1;
            return Ok(None);
        }
        Ok(Some(self.take_map(t, &targets)?))
    }

    /// [`AllocatorCore::on_map`] as the node reports it: the new version with its reason, or
    /// why there is none.
    pub fn map_outcome(&mut self, m: &OccupancyGrid, now: Moment) -> Result<MapOutcome, Refusal> {
        Ok(match self.on_map(m, now)? {
            Some(plan) => {
                let why = format!("new targets map ({} grids)", self.targets().len());
                MapOutcome::Taken(Box::new(NewVersion { why, plan }))
            }
            None if self.map_pending() => MapOutcome::Held,
            None => MapOutcome::Unchanged,
        })
    }

    fn take_map(&mut self, t: f64, targets: &[coverage_core::geom::GridCell]) -> Result<Layer1Plan, TargetsError> {
        self.pending_map = None;
        self.last_map_t = Some(t);
        let (p, _) = self.re.retarget(t, targets, &self.positions)?;
        let p = p.clone();
        self.counters.maps += 1;
        self.counters.reallocations += 1;
        Ok(p)
    }

    /// Whether a map waits for `min_interval_s` to pass since the last map taken.
    pub fn map_pending(&self) -> bool {
        self.pending_map.is_some()
    }

    /// The current targeted grids (the scenario's order until the first map, then map order).
    pub fn targets(&self) -> &[coverage_core::geom::GridCell] {
        self.re.targets()
    }

    /// [`AllocatorCore::on_tick`] with the new version's reason: a held map now taken, or a
    /// change of membership.
    pub fn tick(&mut self, now: Moment) -> Option<NewVersion> {
        let held_map = self.map_pending();
        let plan = self.on_tick(now)?;
        let why = if held_map && !self.map_pending() {
            format!("new targets map ({} grids, held for min_interval_s)", self.targets().len())
        } else {
            "re-allocation".to_string()
        };
        Some(NewVersion { plan, why })
    }

    /// The periodic check: a new plan version to publish, if membership changed.
    pub fn on_tick(&mut self, now: Moment) -> Option<Layer1Plan> {
        let t = self.secs(now);
        if self.last_map_t.is_none_or(|last| t - last >= self.map_interval_s) {
            if let Some(targets) = self.pending_map.take() {
                match self.take_map(t, &targets) {
                    Ok(p) => return Some(p),
                    Err(e) => log::warn!("{}: a held map could not be taken: {e}", crate::topics::TARGETS),
                }
            }
        }
        let p = self.re.poll(t, &self.positions)?.clone();
        self.counters.reallocations += 1;
        Some(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driver::Refused;
    use coverage_core::adaptive::UNASSIGNED;
    use std::time::Duration;

    fn plan() -> Plan {
        let (mut config, _, _) = crate::test_support::paper(3, 0);
        config.adaptive.reallocation.enabled = true;
        crate::plan::Selection::new(config, "clustered-heterogeneous", Some(3), 0).unwrap().prepare().unwrap()
    }

    fn status(id: u32) -> ControllerStatus {
        ControllerStatus { robot_id: id, ..Default::default() }
    }

    #[test]
    fn a_robot_the_backend_takes_out_is_reallocated_though_its_controller_reports() {
        let p = plan();
        let cfg = p.selection.config.adaptive.reallocation.clone();
        let t0 = Moment::ZERO;
        let mut c = AllocatorCore::new(&p, t0);
        let at = |s: f64| t0 + Duration::from_secs_f64(s);
        let mut state = crate::operator::OperatorState::new(6);
        let mut v2 = None;
        let mut t = 0.0;
        while t < 10.0 {
            // Every controller reports, robot 2's too.
            for id in 1..=6 {
                c.on_status(&status(id), at(t)).unwrap();
            }
            if t == 3.0 {
                state.take_out(2);
                c.on_operator_state(&state.to_msg(Default::default())).unwrap();
            }
            if let Some(pl) = c.on_tick(at(t)) {
                v2.get_or_insert((t, pl));
            }
            t += 0.5;
        }
        let (t2, pl) = v2.expect("a re-allocation");
        assert!(t2 >= 3.0 && t2 <= 3.0_f64.max(cfg.min_interval_s) + 0.5, "at {t2}");
        assert_eq!(pl.region_of_robot[1], UNASSIGNED, "robot 2 is out");
        assert!((0..6).filter(|&i| i != 1).all(|i| pl.region_of_robot[i] < 3));
        assert_eq!(c.counters.reallocations, 1, "its statuses do not take it back");
        let mut bad = state.to_msg(Default::default());
        bad.status.clear();
        assert!(c.on_operator_state(&bad).is_err());
    }

    #[test]
    fn a_silent_controller_is_reallocated_and_a_returning_one_taken_back() {
        let p = plan();
        let cfg = p.selection.config.adaptive.reallocation.clone();
        let t0 = Moment::ZERO;
        let mut c = AllocatorCore::new(&p, t0);
        let at = |s: f64| t0 + Duration::from_secs_f64(s);
        let mut v2 = None;
        let mut t = 0.0;
        // Robot 4 stops reporting at once; the others report every 0.5 s.
        while t < 10.0 {
            for id in [1, 2, 3, 5, 6] {
                c.on_status(&status(id), at(t)).unwrap();
            }
            if let Some(pl) = c.on_tick(at(t)) {
                v2.get_or_insert((t, pl));
            }
            t += 0.5;
        }
        let (t2, pl) = v2.expect("a re-allocation");
        assert!(t2 > cfg.lost_after_s && t2 <= cfg.lost_after_s + 0.5, "at {t2}");
        assert_eq!(pl.version, 2);
        assert_eq!(pl.region_of_robot[3], UNASSIGNED);
        assert!((0..6).filter(|&i| i != 3).all(|i| pl.region_of_robot[i] < 3));
        // Robot 4 reports again: taken back after the rejoin streak, not before.
        let back = t;
        let mut v3 = None;
        while t < back + 10.0 {
            for id in 1..=6 {
                c.on_status(&status(id), at(t)).unwrap();
            }
            if let Some(pl) = c.on_tick(at(t)) {
                v3.get_or_insert((t, pl));
            }
            t += 0.5;
        }
        let (t3, pl) = v3.expect("robot 4 back");
        assert!(t3 >= back + cfg.rejoin_after_s, "at {t3}");
        assert_eq!(pl.version, 3);
        assert!(pl.region_of_robot.iter().all(|&j| j < 3));
        assert_eq!(c.counters.reallocations, 2);
        // Bad samples are refused by name.
        assert!(c.on_status(&status(7), at(t)).unwrap_err().to_string().contains("robot_id 7"));
    }

    #[test]
    fn a_targets_map_makes_the_next_version_as_the_headless_retarget_does_and_a_bad_one_changes_nothing() {
        use crate::conv::targets_map;
        use coverage_msgs::builtin_interfaces::Time;
        let mut p = plan();
        p.selection.config.adaptive.reallocation.enabled = false;
        let c0 = &p.selection.config;
        let t0 = Moment::ZERO;
        let mut c = AllocatorCore::new(&p, t0);
        let new = c0.targets("uniform").unwrap();
        let f = c0.field();
        // A bad map: refused by reason, nothing changes.
        let mut bad = targets_map(&f, &new, Time::ZERO);
        bad.info.resolution = 0.25;
        let e = c.on_map(&bad, t0).unwrap_err();
        assert_eq!(e.kind(), crate::inbox::DropKind::Invalid);
        assert!(e.to_string().contains("info.resolution = 0.25"), "{e}");
        assert_eq!((c.plan().version, c.targets()), (1, &p.prepared.targets[..]));
        // The current targets again: nothing to do.
        assert_eq!(c.on_map(&targets_map(&f, &p.prepared.targets, Time::ZERO), t0).unwrap(), None);
        assert_eq!(c.counters.maps_unchanged, 1);
        // Poses move the robots; the new map re-allocates them from there.
        let pos: Vec<Vec2> = c.plan().bases.iter().map(|b| b * 0.5).collect();
        c.on_poses(&crate::conv::pose_array(&pos, Time::ZERO)).unwrap();
        let got = c.on_map(&targets_map(&f, &new, Time::ZERO), t0).unwrap().expect("version 2");
        // The same as the headless runner's call on the same inputs.
        let layer1 = p.layer1();
        let inputs = Layer1Inputs {
            field: f,
            targets: p.prepared.targets.clone(),
            kmeans_seed: c0.allocation.kmeans_seed,
            maco: c0.allocation.maco.clone(),
            regions: 3,
        };
        let models = p.prepared.partitions[&3].models.clone();
        let mut re = Reallocator::new(inputs, layer1, models, &c0.adaptive.reallocation, 0.0);
        let (want, _) = re.retarget(0.0, &new, &pos).unwrap();
        assert_eq!(&got, want);
        assert_eq!((got.version, c.counters.maps, c.counters.reallocations), (2, 1, 1));
        // With re-allocation off the ticks change nothing.
        assert!(c.on_tick(t0 + Duration::from_secs(30)).is_none());
    }

    /// A publisher flooding distinct maps gets at most one plan per `min_interval_s`: a map that
    /// comes sooner is held (the newest replacing an older one) and taken by the tick after the
    /// interval; a map back to the current targets cancels the held one.
    #[test]
    fn maps_sooner_than_min_interval_wait_and_the_newest_is_taken() {
        use crate::conv::targets_map;
        use coverage_msgs::builtin_interfaces::Time;
        let p = plan();
        let c0 = &p.selection.config;
        let interval = Duration::from_secs_f64(c0.adaptive.reallocation.min_interval_s);
        let (f, t0) = (c0.field(), Moment::ZERO);
        let mut c = AllocatorCore::new(&p, t0);
        let a = c0.targets("uniform").unwrap();
        let b = a[1..].to_vec();
        let map = |g: &[coverage_core::geom::GridCell]| targets_map(&f, g, Time::ZERO);
        assert_eq!(c.on_map(&map(&a), t0).unwrap().expect("taken at once").version, 2);
        let soon = t0 + interval / 10;
        for (k, g) in [&p.prepared.targets, &a, &b].into_iter().cycle().take(300).enumerate() {
            assert_eq!(c.on_map(&map(g), soon + Duration::from_micros(k as u64)).unwrap(), None, "map {k}");
        }
        assert!(c.map_pending());
        assert!(c.on_tick(soon + interval / 2).is_none(), "not before the interval");
        let got = c.on_tick(t0 + interval).expect("the held map");
        let row_major = |g: &[coverage_core::geom::GridCell]| {
            let mut v = g.to_vec();
            v.sort_by_key(|c| (c.iy, c.ix));
            v
        };
        assert_eq!((got.version, row_major(c.targets())), (3, row_major(&b)), "the newest held map");
        assert_eq!((c.counters.maps, c.counters.maps_deferred), (2, 200));
        assert!(!c.map_pending());
        // A held map is cancelled by one back to the current targets.
        let later = t0 + interval + interval / 10;
        assert_eq!(c.on_map(&map(&a), later).unwrap(), None);
        assert_eq!(c.on_map(&map(&b), later).unwrap(), None);
        assert!(!c.map_pending());
        assert!(c.on_tick(t0 + interval * 3).is_none());
    }

    /// The reasons the node logs with a new version: a map taken at once, a held map taken by a
    /// tick, a change of membership; and the notes of maps that made none.
    #[test]
    fn each_new_version_says_why_it_was_made() {
        use crate::conv::targets_map;
        use coverage_msgs::builtin_interfaces::Time;
        let p = plan();
        let c0 = &p.selection.config;
        let interval = Duration::from_secs_f64(c0.adaptive.reallocation.min_interval_s);
        let (f, t0) = (c0.field(), Moment::ZERO);
        let mut c = AllocatorCore::new(&p, t0);
        let a = c0.targets("uniform").unwrap();
        let b = a[1..].to_vec();
        let map = |g: &[coverage_core::geom::GridCell]| targets_map(&f, g, Time::ZERO);
        let MapOutcome::Taken(v) = c.map_outcome(&map(&a), t0).unwrap() else { panic!("taken at once") };
        assert_eq!((v.plan.version, v.why), (2, format!("new targets map ({} grids)", a.len())));
        assert_eq!(c.map_outcome(&map(&a), t0).unwrap(), MapOutcome::Unchanged);
        let held = c.map_outcome(&map(&b), t0 + interval / 4).unwrap();
        assert_eq!(held, MapOutcome::Held);
        assert!(held.note().ends_with("held") && MapOutcome::Unchanged.note().contains("nothing changes"));
        // Every robot reports, so only the held map makes the next version.
        for id in 1..=6 {
            c.on_status(&status(id), t0 + interval).unwrap();
        }
        let v = c.tick(t0 + interval).expect("the held map");
        assert_eq!(
            (v.plan.version, v.why),
            (3, format!("new targets map ({} grids, held for min_interval_s)", b.len()))
        );
        // Robot 4 falls silent: a re-allocation.
        let cfg = &c0.adaptive.reallocation;
        let mut t = interval.as_secs_f64();
        let got = loop {
            t += 0.5;
            assert!(t < 60.0, "no re-allocation");
            let now = t0 + Duration::from_secs_f64(t);
            for id in [1, 2, 3, 5, 6] {
                c.on_status(&status(id), now).unwrap();
            }
            if let Some(v) = c.tick(now) {
                break v;
            }
        };
        assert_eq!((got.plan.version, got.why.as_str()), (4, "re-allocation"));
        assert_eq!(got.plan.region_of_robot[3], UNASSIGNED);
        assert!(t > cfg.lost_after_s);
    }

    /// Samples go to their handler and a map's version comes back; the periodic check runs
    /// only when due.
    #[test]
    fn inputs_are_dispatched_and_the_check_runs_every_tick() {
        use crate::conv::targets_map;
        use coverage_msgs::builtin_interfaces::Time;
        let p = plan();
        let (f, t0) = (p.selection.config.field(), Moment::ZERO);
        let mut c = AllocatorCore::new(&p, t0);
        assert_eq!(c.on_input(AllocatorInput::Status(status(2)), t0).unwrap(), None);
        assert_eq!(c.counters.statuses, 1);
        assert!(c.on_input(AllocatorInput::Status(status(9)), t0).is_err());
        let pos = crate::conv::pose_array(&c.plan().bases.clone(), Time::ZERO);
        assert_eq!(c.on_input(AllocatorInput::Poses(pos), t0).unwrap(), None);
        assert_eq!(c.counters.poses, 1);
        let same = targets_map(&f, &p.prepared.targets, Time::ZERO);
        assert_eq!(c.on_input(AllocatorInput::Map(same), t0).unwrap(), None);
        let new = targets_map(&f, &p.selection.config.targets("uniform").unwrap(), Time::ZERO);
        let v = c.on_input(AllocatorInput::Map(new), t0).unwrap().expect("a new version");
        assert_eq!(v.plan.version, 2);
        assert_eq!(c.next_wake(), t0 + TICK);
        let before = c.ticker;
        assert_eq!(c.on_wake(t0 + TICK / 2), None);
        assert_eq!(c.ticker, before, "not due: not run");
        assert_eq!(c.on_wake(t0 + TICK), None, "due: run, nothing changed");
        assert_eq!(c.next_wake(), t0 + TICK * 2);
    }
}
