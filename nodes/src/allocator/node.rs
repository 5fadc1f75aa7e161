//! The task allocator as a [`NodeCore`]: layer 1's assignments out at start (latched), then the
//! online part ([`AllocatorCore`]): controller statuses (with `adaptive.reallocation`), poses
//! and targets maps in, a new plan version out when membership or the targets change.

use super::core::{AllocatorCore, AllocatorInput, AllocatorOutcome};
use super::report;
use crate::driver::{malformed, Check, Io, NodeCore, Out};
use crate::inbox::Inbox;
use crate::plan::Plan;
use crate::refusal::Refusal;
use crate::time::Moment;
use crate::topics;
use coverage_core::layer1::Layer1Plan;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;

pub struct AllocatorNode<'p> {
    plan: &'p Plan,
    core: Option<AllocatorCore>,
    out: Option<Out<RegionAssignment>>,
    /// The samples of the newest version.
    msgs: Vec<RegionAssignment>,
}

impl<'p> AllocatorNode<'p> {
    pub fn new(plan: &'p Plan) -> AllocatorNode<'p> {
        AllocatorNode { plan, core: None, out: None, msgs: Vec::new() }
    }

    /// Publishes plan version `p` (every region's sample), each region logged as `line` says.
    fn send(&mut self, p: &Layer1Plan, line: fn(&RegionAssignment) -> String, io: &mut Io<'_, AllocatorInput>) {
        let Some(out) = self.out else { return };
        self.msgs = crate::assignment::assignment_messages(p, io.stamp());
        for m in &self.msgs {
            log::info!("{}", line(m));
            io.publish(out, m.clone());
        }
    }

    /// A new plan version: announced (warned: the team changes), then published.
    fn publish(&mut self, v: Option<super::core::NewVersion>, io: &mut Io<'_, AllocatorInput>) {
        if let Some(v) = v {
            log::warn!("{}", report::version_line(&v.plan, &v.why));
            self.send(&v.plan, report::region_brief, io);
        }
    }
}

impl NodeCore for AllocatorNode<'_> {
    type Input = AllocatorInput;
    type Refusal = Refusal;
    type Outcome = AllocatorOutcome;

    fn start(&mut self, io: &mut Io<'_, AllocatorInput>) {
        let plan = self.plan;
        self.out = Some(io.advertise(topics::ASSIGNMENTS, plan.l()));
        self.send(&plan.layer1(), report::region_line, io);
        let cfg = &plan.selection.config.adaptive.reallocation;
        if cfg.enabled {
            let status = |_, s| AllocatorInput::Status(s);
            io.subscribe_each(plan.selection.robots, topics::controller_status, 1, Check::Validate, status);
            io.subscribe(crate::operator::STATE_TOPIC, 1, Check::Validate, AllocatorInput::OperatorState);
            log::info!("{}", report::reallocation_line(cfg));
        }
        io.subscribe(topics::POSES, 1, Check::Validate, AllocatorInput::Poses);
        // Decoded only: the core names what is wrong with a map.
        io.subscribe(topics::TARGETS, 1, Check::DecodeOnly, AllocatorInput::Map);
        log::info!("a targets map on {} replaces the targeted grids", topics::TARGETS);
        self.core = Some(AllocatorCore::new(plan, io.now()));
    }

    fn on_input(&mut self, input: AllocatorInput, io: &mut Io<'_, AllocatorInput>) -> Result<(), Refusal> {
        let Some(core) = self.core.as_mut() else { return Ok(()) };
        let v = core.on_input(input, io.now())?;
        self.publish(v, io);
        Ok(())
    }

    fn next_wake(&self) -> Option<Moment> {
        self.core.as_ref().map(AllocatorCore::next_wake)
    }

    fn on_wake(&mut self, io: &mut Io<'_, AllocatorInput>) {
        let v = self.core.as_mut().and_then(|c| c.on_wake(io.now()));
        self.publish(v, io);
    }

    fn finish(self, inbox: &Inbox) -> AllocatorOutcome {
        let counters = self.core.map(|c| c.counters).unwrap_or_default();
        AllocatorOutcome { assignments: self.msgs, counters, maps_dropped: malformed(inbox, Some(topics::TARGETS)) }
    }
}
