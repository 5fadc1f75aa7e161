//! The density server as a [`NodeCore`]: its inputs (the assignments, `/swarm/poses`), its
//! outputs (each robot's patch, the region status, the density grid for displays) and the grid's
//! rate, around [`DensityCore`].

use super::core::{DensityCore, DensityOutcome};
use crate::driver::{Check, Io, NodeCore, Out};
use crate::inbox::{DropKind, Inbox};
use crate::params::as_f64;
use crate::refusal::Refusal;
use crate::time::{Every, Moment};
use crate::topics;
use crate::viz;
use coverage_msgs::coverage_swarm_msgs::{DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_msgs::nav_msgs::OccupancyGrid;
use ros2_client::ParameterValue;
use std::collections::BTreeMap;
use std::time::Duration;

pub enum DensityInput {
    Assignment(Box<RegionAssignment>),
    Poses(PoseArray),
}

/// Region J's density server: [`DensityCore`] and what it publishes.
pub struct DensityNode {
    pub core: DensityCore,
    region: usize,
    /// Density grids per second of the node's clock at most (0: none).
    grid_rate_hz: f64,
    /// `use_sim_time`: a grid after every round(1 / (rate · dt))-th step (the same steps every
    /// run, so a bag of a lockstep run is reproducible), not by the clock.
    grids_on_steps: bool,
    next_grid: Moment,
    grid_factor: u32,
    grid_topic: String,
    outs: Option<(Out<RegionStatus>, Out<OccupancyGrid>)>,
    patches: BTreeMap<u32, Out<DensityPatch>>,
    /// "Waiting for the assignment" every 5 s until it comes.
    waiting: Every,
}

impl DensityNode {
    pub fn new(core: DensityCore, grid_rate_hz: f64) -> DensityNode {
        let region = core.region() as usize;
        DensityNode {
            core,
            region,
            grid_rate_hz,
            grids_on_steps: false,
            next_grid: Moment::ZERO,
            grid_factor: 1,
            grid_topic: topics::density_grid(region),
            outs: None,
            patches: BTreeMap::new(),
            waiting: Every::starting(Moment::ZERO, Duration::from_secs(5)),
        }
    }

    /// Density grids on sim-time steps (with `use_sim_time`) instead of the node's clock.
    pub fn grids_on_steps(mut self, on: bool) -> DensityNode {
        self.grids_on_steps = on;
        self
    }

    /// Whether a grid is due now (`now` the node's clock, `step` the state's step).
    fn grid_due(&self, now: Moment, step: u64) -> bool {
        if self.grid_rate_hz <= 0.0 {
            return false;
        }
        if self.grids_on_steps {
            let dt = self.core.assignment().map_or(0.0, |a| a.dt_s);
            return crate::bag::every_steps(self.grid_rate_hz, dt).is_some_and(|e| step.is_multiple_of(e));
        }
        now >= self.next_grid
    }

    fn on_assignment(&mut self, a: RegionAssignment, io: &mut Io<'_, DensityInput>) -> Result<(), Refusal> {
        let Some(ids) = self.core.on_assignment(&a)? else { return Ok(()) };
        for id in ids {
            self.patches.entry(id).or_insert_with(|| io.advertise(&topics::density_patch(id as usize), 1));
        }
        io.learn_plan(&a);
        io.learn("resolution_m", ParameterValue::Double(a.resolution_m));
        if let Some(g) = self.core.geom() {
            self.grid_factor = viz::grid_factor(g.nx, g.ny, viz::SAMPLE_LIMIT_BYTES);
            if self.grid_factor > 1 {
                log::info!(
                    "region {}: {}×{} raster: density grid downsampled by {} to stay under {} B",
                    self.region,
                    g.nx,
                    g.ny,
                    self.grid_factor,
                    viz::SAMPLE_LIMIT_BYTES
                );
            }
        }
        match self.core.take_pending() {
            Some(p) => self.on_poses(p, io),
            None => Ok(()),
        }
    }

    fn on_poses(&mut self, p: PoseArray, io: &mut Io<'_, DensityInput>) -> Result<(), Refusal> {
        let Some(out) = self.core.on_poses(p)? else { return Ok(()) };
        let Some((status_out, grid_out)) = self.outs else { return Ok(()) };
        for (id, m) in out.patches {
            if let Some(&o) = self.patches.get(&id) {
                io.publish(o, m);
            }
        }
        if let Some(st) = out.status {
            io.publish(status_out, st);
        }
        let now = io.now();
        let step = self.core.state().map_or(0, |s| s.step_index());
        if out.replay || !self.grid_due(now, step) {
            return Ok(());
        }
        self.next_grid = now + crate::conv::period_from_hz(self.grid_rate_hz);
        if let (Some(state), Some(clock)) = (self.core.state(), self.core.clock()) {
            if io.subscription_count(&self.grid_topic) > 0 {
                io.publish(grid_out, viz::density_grid(state, clock.stamp(state.step_index()), self.grid_factor));
                self.core.counters.grids += 1;
            }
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
        self.outs = Some((io.advertise(&topics::region_status(self.region), 1), io.advertise(&self.grid_topic, 1)));
        self.waiting = Every::starting(io.now(), self.waiting.period);
    }

    fn on_input(&mut self, input: DensityInput, io: &mut Io<'_, DensityInput>) -> Result<(), Refusal> {
        match input {
            DensityInput::Assignment(a) => self.on_assignment(*a, io),
            DensityInput::Poses(p) => self.on_poses(p, io),
        }
    }

    fn on_param(&mut self, name: &str, value: &ParameterValue, io: &mut Io<'_, DensityInput>) {
        if let ("grid_rate_hz", Some(hz)) = (name, as_f64(value)) {
            self.grid_rate_hz = hz;
            self.next_grid = io.now();
        }
    }

    fn next_wake(&self) -> Option<Moment> {
        self.core.assignment().is_none().then(|| self.waiting.next())
    }

    fn on_wake(&mut self, io: &mut Io<'_, DensityInput>) {
        if self.waiting.fire(io.now()) && self.core.assignment().is_none() {
            log::info!(
                "region {}: waiting for its assignment on {} (is task_allocator running on this ROS_DOMAIN_ID?)",
                self.region,
                topics::ASSIGNMENTS
            );
        }
    }

    fn finish(self, inbox: &Inbox) -> DensityOutcome {
        let mut out = self.core.counters;
        out.malformed = inbox.dropped_of_kind(DropKind::Undecodable) + inbox.dropped_of_kind(DropKind::Invalid);
        out
    }
}
