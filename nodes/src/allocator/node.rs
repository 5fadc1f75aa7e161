//! The task allocator as a [`NodeCore`]: layer 1's assignments out at start (latched), then the
//! online part ([`AllocatorCore`]): controller statuses (with `adaptive.reallocation`), poses
//! and targets maps in, a new plan version out when membership or the targets change.

use super::core::{AllocatorCore, AllocatorCounters};
use crate::driver::{Check, Io, NodeCore, Out};
use crate::inbox::{DropKind, Inbox};
use crate::plan::Plan;
use crate::refusal::Refusal;
use crate::time::{Every, Moment};
use crate::topics;
use coverage_core::adaptive::UNASSIGNED;
use coverage_core::layer1::Layer1Plan;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, RegionAssignment};
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_msgs::nav_msgs::OccupancyGrid;
use std::time::Duration;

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

/// How often membership is checked.
const TICK: Duration = Duration::from_millis(100);

pub struct AllocatorNode<'p> {
    plan: &'p Plan,
    core: Option<AllocatorCore>,
    out: Option<Out<RegionAssignment>>,
    /// The samples of the newest version.
    msgs: Vec<RegionAssignment>,
    tick: Every,
}

impl<'p> AllocatorNode<'p> {
    pub fn new(plan: &'p Plan) -> AllocatorNode<'p> {
        AllocatorNode { plan, core: None, out: None, msgs: Vec::new(), tick: Every::starting(Moment::ZERO, TICK) }
    }

    /// Publishes plan version `p` (every region's sample).
    fn publish(&mut self, p: &Layer1Plan, why: &str, io: &mut Io<'_, AllocatorInput>) {
        let members: Vec<usize> =
            (0..p.robots()).filter(|&i| p.region_of_robot[i] != UNASSIGNED).map(|i| i + 1).collect();
        log::warn!("{why}: plan version {} with ℓ = {} for robots {members:?}", p.version, p.l());
        self.send(crate::assignment::assignment_messages(p, io.stamp()), io, true);
    }

    fn send(&mut self, msgs: Vec<RegionAssignment>, io: &mut Io<'_, AllocatorInput>, brief: bool) {
        let Some(out) = self.out else { return };
        for m in &msgs {
            if brief {
                log::info!("  region {}/{}: robots {:?}", m.region_index, m.region_count, m.robot_ids);
            } else {
                log::info!(
                    "region {}/{}: robots {:?}, area {:.2} m², ε(M-ACO) = {:.4}",
                    m.region_index,
                    m.region_count,
                    m.robot_ids,
                    m.area_m2,
                    m.maco_efficiency
                );
            }
            io.publish(out, m.clone());
        }
        self.msgs = msgs;
    }
}

impl NodeCore for AllocatorNode<'_> {
    type Input = AllocatorInput;
    type Refusal = Refusal;
    type Outcome = AllocatorOutcome;

    fn start(&mut self, io: &mut Io<'_, AllocatorInput>) {
        let plan = self.plan;
        self.out = Some(io.advertise(topics::ASSIGNMENTS, plan.l()));
        self.send(crate::assignment::assignment_messages(&plan.layer1(), io.stamp()), io, false);
        let cfg = &plan.selection.config.adaptive.reallocation;
        if cfg.enabled {
            for i in 1..=plan.selection.robots {
                io.subscribe(&topics::controller_status(i), 1, Check::Validate, AllocatorInput::Status);
            }
            io.subscribe(crate::operator::STATE_TOPIC, 1, Check::Validate, AllocatorInput::OperatorState);
            log::info!(
                "adaptive re-allocation on: a robot silent for {} s is lost, one heard for {} s is back, at most one change per {} s",
                cfg.lost_after_s,
                cfg.rejoin_after_s,
                cfg.min_interval_s
            );
        }
        io.subscribe(topics::POSES, 1, Check::Validate, AllocatorInput::Poses);
        // Decoded only: the core names what is wrong with a map.
        io.subscribe(topics::TARGETS, 1, Check::DecodeOnly, AllocatorInput::Map);
        log::info!("a targets map on {} replaces the targeted grids", topics::TARGETS);
        self.core = Some(AllocatorCore::new(plan, io.now()));
        self.tick = Every::starting(io.now(), TICK);
    }

    fn on_input(&mut self, input: AllocatorInput, io: &mut Io<'_, AllocatorInput>) -> Result<(), Refusal> {
        let Some(core) = self.core.as_mut() else { return Ok(()) };
        match input {
            AllocatorInput::Status(s) => core.on_status(&s, io.now()),
            AllocatorInput::Poses(p) => core.on_poses(&p),
            AllocatorInput::OperatorState(m) => core.on_operator_state(&m),
            AllocatorInput::Map(m) => match core.on_map(&m, io.now())? {
                Some(p) => {
                    let why = format!("new targets map ({} grids)", core.targets().len());
                    self.publish(&p, &why, io);
                    Ok(())
                }
                None if core.map_pending() => {
                    log::debug!("{}: a map sooner than min_interval_s after the last one taken; held", topics::TARGETS);
                    Ok(())
                }
                None => {
                    log::debug!("{}: the current targets again; nothing changes", topics::TARGETS);
                    Ok(())
                }
            },
        }
    }

    fn next_wake(&self) -> Option<Moment> {
        self.core.as_ref().map(|_| self.tick.next())
    }

    fn on_wake(&mut self, io: &mut Io<'_, AllocatorInput>) {
        let Some(core) = self.core.as_mut() else { return };
        if !self.tick.fire(io.now()) {
            return;
        }
        let held_map = core.map_pending();
        if let Some(p) = core.on_tick(io.now()) {
            let why = if held_map && !core.map_pending() {
                format!("new targets map ({} grids, held for min_interval_s)", core.targets().len())
            } else {
                "re-allocation".to_string()
            };
            self.publish(&p, &why, io);
        }
    }

    fn finish(self, inbox: &Inbox) -> AllocatorOutcome {
        let maps_dropped = inbox.dropped_of(topics::TARGETS, DropKind::Invalid)
            + inbox.dropped_of(topics::TARGETS, DropKind::Undecodable);
        let counters = self.core.map(|c| c.counters).unwrap_or_default();
        AllocatorOutcome { assignments: self.msgs, counters, maps_dropped }
    }
}
