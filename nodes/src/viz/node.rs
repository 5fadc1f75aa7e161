//! swarm_viz as a [`NodeCore`]: the assignments and a sampled `/swarm/poses` in, one
//! `/swarm/markers` MarkerArray per tick out, built only while a subscriber is discovered.

use super::core::{VizCore, VizEvent, VizOutcome};
use crate::driver::{Check, InputId, Io, NodeCore, Out};
use crate::inbox::Inbox;
use crate::params::as_f64;
use crate::refusal::Refusal;
use crate::time::{Every, Moment};
use crate::topics::{ASSIGNMENTS, MARKERS, POSES};
use coverage_msgs::visualization_msgs::MarkerArray;
use ros2_client::ParameterValue;

/// Pose samples kept between two ticks (older ones only thin the trajectories out).
const POSES_DEPTH: usize = 128;

pub struct VizNode {
    pub core: VizCore,
    ticker: Every,
    poses: Option<InputId>,
    markers: Option<Out<MarkerArray>>,
}

impl VizNode {
    pub fn new(rate_hz: f64, trail_s: f64) -> VizNode {
        let ticker = Every::starting(Moment::ZERO, crate::conv::period_from_hz(rate_hz));
        VizNode { core: VizCore::new(trail_s), ticker, poses: None, markers: None }
    }
}

impl NodeCore for VizNode {
    type Input = VizEvent;
    type Refusal = Refusal;
    type Outcome = VizOutcome;

    fn start(&mut self, io: &mut Io<'_, VizEvent>) {
        io.subscribe(ASSIGNMENTS, 64, Check::Validate, |a| VizEvent::Assignment(Box::new(a)));
        // Sampled, not streamed: drained at each tick, so this node does not wake for every step.
        self.poses = Some(io.subscribe_polled(POSES, POSES_DEPTH, VizEvent::Poses));
        self.markers = Some(io.advertise(MARKERS, 1));
        self.ticker = Every::starting(io.now(), self.ticker.period);
    }

    fn on_input(&mut self, input: VizEvent, io: &mut Io<'_, VizEvent>) -> Result<(), Refusal> {
        let VizEvent::Assignment(a) = input else { return Ok(()) };
        let learned = self.core.on_assignment(*a)?;
        io.learn_all(learned);
        Ok(())
    }

    fn on_param(&mut self, name: &str, value: &ParameterValue, io: &mut Io<'_, VizEvent>) {
        if let ("rate_hz", Some(hz)) = (name, as_f64(value)) {
            self.ticker.reset(io.now(), crate::conv::period_from_hz(hz));
        }
    }

    fn next_wake(&self) -> Option<Moment> {
        Some(self.ticker.next())
    }

    fn on_wake(&mut self, io: &mut Io<'_, VizEvent>) {
        if !self.ticker.fire(io.now()) || self.core.robots().is_none() {
            return;
        }
        let samples = self.poses.map(|id| io.drain(id, POSES_DEPTH)).unwrap_or_default();
        self.core
            .take_poses(samples.into_iter().filter_map(|e| if let VizEvent::Poses(p) = e { Some(p) } else { None }));
        if io.subscription_count(MARKERS) == 0 {
            self.core.out.unmatched_ticks += 1;
            return;
        }
        if let (Some(out), Some(m)) = (self.markers, self.core.markers()) {
            io.publish(out, m);
        }
    }

    fn finish(self, inbox: &Inbox) -> VizOutcome {
        let out = self.core.out;
        VizOutcome { malformed: out.malformed + inbox.dropped(), ..out }
    }
}
