//! The density server as a [`NodeCore`]: its inputs (the assignments, `/swarm/poses`), its
//! outputs (each robot's patch, the region status, the density grid for displays) and the grid's
//! rate, around [`DensityCore`].

use super::core::{learned, DensityCore, DensityInput, DensityOutcome};
use super::grid::GridSchedule;
use crate::driver::{malformed, AssignmentWait, Check, Io, NodeCore, Out, OutMap};
use crate::inbox::Inbox;
use crate::params::as_f64;
use crate::refusal::Refusal;
use crate::time::Moment;
use crate::topics;
use coverage_msgs::coverage_swarm_msgs::{DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_msgs::nav_msgs::OccupancyGrid;
use ros2_client::ParameterValue;

/// Region J's density server: [`DensityCore`] and what it publishes.
pub struct DensityNode {
    pub core: DensityCore,
    grid: GridSchedule,
    outs: Option<(Out<RegionStatus>, Out<OccupancyGrid>)>,
    patches: OutMap<DensityPatch>,
    waiting: AssignmentWait,
}

impl DensityNode {
    pub fn new(core: DensityCore, grid: GridSchedule) -> DensityNode {
        let waiting = AssignmentWait::new(format!("region {}", core.region()));
        DensityNode { core, grid, outs: None, patches: OutMap::new(topics::density_patch), waiting }
    }

    fn on_assignment(&mut self, a: RegionAssignment, io: &mut Io<'_, DensityInput>) -> Result<(), Refusal> {
        let Some(ids) = self.core.on_assignment(&a)? else { return Ok(()) };
        self.patches.advertise(ids, 1, io);
        io.learn_all(learned(&a));
        self.grid.fit(&self.core);
        match self.core.take_pending() {
            Some(p) => self.on_poses(p, io),
            None => Ok(()),
        }
    }

    fn on_poses(&mut self, p: PoseArray, io: &mut Io<'_, DensityInput>) -> Result<(), Refusal> {
        let Some(out) = self.core.on_poses(p)? else { return Ok(()) };
        let Some((status_out, grid_out)) = self.outs else { return Ok(()) };
        self.patches.publish(out.patches, io);
        if let Some(st) = out.status {
            io.publish(status_out, st);
        }
        let now = io.now();
        if let Some(g) = self.grid.after_step(&mut self.core, out.replay, now, |t| io.subscription_count(t) > 0) {
            io.publish(grid_out, g);
        }
        Ok(())
    }
}

impl NodeCore for DensityNode {
    type Input = DensityInput;
    type Refusal = Refusal;
    type Outcome = DensityOutcome;

    fn start(&mut self, io: &mut Io<'_, DensityInput>) {
        // Depth 64: every region's sample of a few plan versions (ℓ is not known before the first).
        io.subscribe(topics::ASSIGNMENTS, 64, Check::Validate, |a| DensityInput::Assignment(Box::new(a)));
        io.subscribe(topics::POSES, 1, Check::Validate, DensityInput::Poses);
        // The grid's publisher always exists (its rate is live); nothing is built or sent while
        // the rate is 0 or no one subscribes.
        let status = io.advertise(&topics::region_status(self.core.region() as usize), 1);
        self.outs = Some((status, io.advertise(&topics::density_grid(self.core.region() as usize), 1)));
        self.waiting.start(io.now());
    }

    fn on_input(&mut self, input: DensityInput, io: &mut Io<'_, DensityInput>) -> Result<(), Refusal> {
        match input {
            DensityInput::Assignment(a) => self.on_assignment(*a, io),
            DensityInput::Poses(p) => self.on_poses(p, io),
        }
    }

    fn on_param(&mut self, name: &str, value: &ParameterValue, io: &mut Io<'_, DensityInput>) {
        if let ("grid_rate_hz", Some(hz)) = (name, as_f64(value)) {
            self.grid.set_rate(hz, io.now());
        }
    }

    fn next_wake(&self) -> Option<Moment> {
        self.waiting.next(self.core.assignment().is_some())
    }

    fn on_wake(&mut self, io: &mut Io<'_, DensityInput>) {
        self.waiting.on_wake(io.now(), self.core.assignment().is_some());
    }

    fn finish(self, inbox: &Inbox) -> DensityOutcome {
        DensityOutcome { malformed: malformed(inbox, None), ..self.core.counters }
    }
}
