//! swarm_viz as a [`NodeCore`]: the assignments and a sampled `/swarm/poses` in, one
//! `/swarm/markers` MarkerArray per tick out, built only while a subscriber is discovered.

use super::markers::{marker_array_bytes, swarm_markers, Trails, VizInput, SAMPLE_LIMIT_BYTES, TRAIL_EVERY_S};
use crate::conv::positions;
use crate::driver::{Check, InputId, Io, NodeCore, Out};
use crate::inbox::Inbox;
use crate::params::as_f64;
use crate::refusal::Refusal;
use crate::time::{Every, Moment};
use crate::topics::{ASSIGNMENTS, MARKERS, POSES};
use coverage_core::geom::Vec2;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_msgs::visualization_msgs::MarkerArray;
use ros2_client::ParameterValue;

/// Pose samples kept between two ticks (older ones only thin the trajectories out).
const POSES_DEPTH: usize = 128;

/// Counters of one swarm_viz run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VizOutcome {
    /// MarkerArrays published.
    pub published: u64,
    /// Ticks that built nothing because no subscriber was discovered.
    pub unmatched_ticks: u64,
    /// Malformed samples dropped (assignments, poses).
    pub malformed: u64,
}

pub enum VizEvent {
    Assignment(Box<RegionAssignment>),
    Poses(PoseArray),
}

pub struct VizNode {
    ticker: Every,
    poses: Option<InputId>,
    markers: Option<Out<MarkerArray>>,
    /// n and ℓ from the first assignment.
    team: Option<(usize, usize)>,
    assignments: Vec<RegionAssignment>,
    latest: Option<(Time, Vec<Vec2>)>,
    trails: Trails,
    warned_size: bool,
    out: VizOutcome,
}

impl VizNode {
    pub fn new(rate_hz: f64, trail_s: f64) -> VizNode {
        VizNode {
            ticker: Every::starting(Moment::ZERO, crate::conv::period_from_hz(rate_hz)),
            poses: None,
            markers: None,
            team: None,
            assignments: Vec::new(),
            latest: None,
            trails: Trails::new(trail_s, TRAIL_EVERY_S),
            warned_size: false,
            out: VizOutcome::default(),
        }
    }

    /// Takes the pose samples received since the last tick: valid ones extend the trails and
    /// become the latest.
    fn take_poses(&mut self, n: usize, io: &mut Io<'_, VizEvent>) {
        let Some(id) = self.poses else { return };
        for p in io.drain(id, POSES_DEPTH) {
            let VizEvent::Poses(p) = p else { continue };
            if p.poses.len() != n {
                self.out.malformed += 1;
                log::warn!("{POSES}: dropped: {} poses, expected {n}", p.poses.len());
                continue;
            }
            let pos = positions(&p);
            self.trails.push(p.header.stamp.to_secs_f64(), &pos);
            self.latest = Some((p.header.stamp, pos));
        }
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
        let (n, l) = match self.team {
            Some(t) => t,
            None => {
                io.learn_plan(&a);
                *self.team.insert((a.robot_count as usize, a.region_count as usize))
            }
        };
        if a.robot_count as usize != n || a.region_count as usize != l {
            return Err(Refusal::OtherTeam {
                region: a.region_index,
                robots: a.robot_count,
                regions: a.region_count,
                n,
                l,
            });
        }
        if !self.assignments.iter().any(|b| b.region_index == a.region_index) {
            log::info!("region {}: robots {:?}", a.region_index, a.robot_ids);
        }
        self.assignments.retain(|b| b.region_index != a.region_index);
        self.assignments.push(*a);
        self.assignments.sort_by_key(|b| b.region_index);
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
        if !self.ticker.fire(io.now()) {
            return;
        }
        let Some((n, _)) = self.team else { return };
        self.take_poses(n, io);
        if io.subscription_count(MARKERS) == 0 {
            self.out.unmatched_ticks += 1;
            return;
        }
        let (Some((stamp, pos)), Some(out)) = (&self.latest, self.markers) else { return };
        let m = swarm_markers(&VizInput {
            stamp: *stamp,
            assignments: &self.assignments,
            positions: pos,
            trails: &self.trails,
        });
        if !self.warned_size && marker_array_bytes(&m) > SAMPLE_LIMIT_BYTES {
            self.warned_size = true;
            log::warn!("{MARKERS}: ~{} B per sample exceeds {SAMPLE_LIMIT_BYTES} B", marker_array_bytes(&m));
        }
        io.publish(out, m);
        self.out.published += 1;
    }

    fn finish(self, inbox: &Inbox) -> VizOutcome {
        VizOutcome { malformed: self.out.malformed + inbox.dropped(), ..self.out }
    }
}
