//! The controller's inputs and what each asks of its shell ([`Reaction`]), without I/O: the
//! assignment (parameters to learn, or the reason the robot must not fly), the poses and the
//! patch (commands and statuses), the battery state.

use super::core::{AssignmentRefused, ControllerCore, ControllerOutcome, ControllerOutput};
use super::{live, PoseSource};
use crate::driver::malformed;
use crate::inbox::Inbox;
use crate::refusal::Refusal;
use crate::time::Moment;
use crate::topics;
use coverage_msgs::coverage_swarm_msgs::{DensityPatch, RegionAssignment};
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped};
use coverage_msgs::sensor_msgs::BatteryState;
use ros2_client::ParameterValue;

/// One received sample of the controller.
pub enum ControllerInput {
    Assignment(Box<RegionAssignment>),
    Pose(PoseStamped),
    Poses(PoseArray),
    Patch(DensityPatch),
    Battery(BatteryState),
}

impl PoseSource {
    /// Whether robot N's own pose comes from `/robot_N/pose`.
    pub fn reads_own_pose(self) -> bool {
        self == PoseSource::Topic
    }

    /// Whether `/swarm/poses` is read.
    pub fn reads_swarm_poses(self) -> bool {
        matches!(self, PoseSource::Swarm | PoseSource::Topic)
    }

    /// Whether `/robot_N/battery_state` is read. Batteries come with the plan; a robot on patch
    /// positions cannot fly home (it refuses such a plan), so only the others listen to theirs.
    pub fn reads_battery(self) -> bool {
        self != PoseSource::Patch
    }
}

/// What the shell does after an input.
#[derive(Debug, Default, PartialEq)]
pub struct Reaction {
    /// To publish, in order.
    pub outputs: Vec<ControllerOutput>,
    /// Read-only parameters learned (from an accepted assignment).
    pub learned: Vec<(&'static str, ParameterValue)>,
    /// The assignment contradicts this robot's start facts: the node stops with the reason.
    pub refused: Option<AssignmentRefused>,
}

impl From<Vec<ControllerOutput>> for Reaction {
    fn from(outputs: Vec<ControllerOutput>) -> Reaction {
        Reaction { outputs, ..Reaction::default() }
    }
}

impl ControllerCore {
    /// One validated sample at wall time `now`.
    pub fn on_input(&mut self, input: ControllerInput, now: Moment) -> Result<Reaction, Refusal> {
        Ok(match input {
            ControllerInput::Assignment(a) => self.assignment_reaction(&a, now),
            ControllerInput::Pose(p) => self.on_pose(&p, now)?.into(),
            ControllerInput::Poses(p) => self.on_poses(&p, now)?.into(),
            ControllerInput::Patch(m) => self.on_patch(&m, now)?.into(),
            ControllerInput::Battery(m) => self.on_battery(&m).map(|()| Reaction::default())?,
        })
    }

    /// The run's counters, with the samples dropped before they reached the core (`inbox`).
    pub fn into_outcome(self, inbox: &Inbox) -> ControllerOutcome {
        let bad = |t: &str| malformed(inbox, Some(t));
        let robot = self.robot() as usize;
        let mut out = self.out;
        out.malformed_pose = bad(&topics::pose(robot));
        out.malformed_patch = bad(&topics::density_patch(robot));
        out.malformed_other = bad(topics::POSES) + bad(topics::ASSIGNMENTS);
        out
    }

    /// An accepted assignment teaches the plan's and the robot's parameters and answers the
    /// newest pose if its inputs are in; another region's or a repeat changes nothing.
    fn assignment_reaction(&mut self, a: &RegionAssignment, now: Moment) -> Reaction {
        match self.on_assignment(a) {
            Err(e) => Reaction { refused: Some(e), ..Reaction::default() },
            Ok(None) => Reaction::default(),
            Ok(Some(acc)) => {
                let mut learned = crate::params::plan_values(a).to_vec();
                learned.extend(live::learned(&acc, self.params()));
                Reaction { outputs: self.after_assignment(now), learned, refused: None }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{GainOverrides, HardwareFacts, PoseSource, SyncPolicy};
    use std::time::Duration;

    fn core(facts: HardwareFacts) -> ControllerCore {
        let stale = Duration::from_millis(500);
        ControllerCore::new(2, PoseSource::Swarm, SyncPolicy::Step, 50, stale, facts, GainOverrides::default())
    }

    fn assignments() -> Vec<RegionAssignment> {
        let (_, _, plan) = crate::test_support::paper(3, 0);
        crate::assignment::assignment_messages(&plan, Default::default())
    }

    #[test]
    fn an_accepted_assignment_teaches_the_plan_and_the_robots_parameters() {
        let msgs = assignments();
        let (mine, other): (Vec<_>, Vec<_>) = msgs.into_iter().partition(|m| m.robot_ids.contains(&2));
        let mut c = core(HardwareFacts::default());
        let r = c.on_input(ControllerInput::Assignment(Box::new(other[0].clone())), Moment::ZERO).unwrap();
        assert_eq!(r, Reaction::default(), "another region's");
        let r = c.on_input(ControllerInput::Assignment(Box::new(mine[0].clone())), Moment::ZERO).unwrap();
        let names: Vec<&str> = r.learned.iter().map(|(n, _)| *n).collect();
        let plan: Vec<&str> = crate::params::plan_values(&mine[0]).iter().map(|(n, _)| *n).collect();
        assert_eq!(names[..plan.len()], plan[..]);
        assert!(names.ends_with(&["approach_gain_per_s", "barrier_gain"]), "{names:?}");
        assert!(r.refused.is_none() && r.outputs.is_empty(), "no pose yet: nothing to answer");
        assert!(c.assigned());
        let again = c.on_input(ControllerInput::Assignment(Box::new(mine[0].clone())), Moment::ZERO).unwrap();
        assert_eq!(again, Reaction::default(), "a repeat");
    }

    #[test]
    fn an_assignment_against_the_robots_facts_stops_it_and_bad_samples_are_refused() {
        let a = assignments().into_iter().find(|m| m.robot_ids.contains(&2)).unwrap();
        let mut c = core(HardwareFacts { radius_m: Some(123.0), ..HardwareFacts::default() });
        let r = c.on_input(ControllerInput::Assignment(Box::new(a)), Moment::ZERO).unwrap();
        assert!(matches!(r.refused, Some(AssignmentRefused::FactDiffers { name: "radius_m", .. })), "{r:?}");
        assert!(r.learned.is_empty() && !c.assigned());
        let poses = PoseArray { header: Default::default(), poses: Vec::new() };
        assert!(c.on_input(ControllerInput::Poses(poses), Moment::ZERO).is_err(), "frame and count");
    }

    #[test]
    fn each_pose_source_reads_its_topics() {
        let reads = |p: PoseSource| (p.reads_own_pose(), p.reads_swarm_poses(), p.reads_battery());
        assert_eq!(reads(PoseSource::Patch), (false, false, false));
        assert_eq!(reads(PoseSource::Swarm), (false, true, true));
        assert_eq!(reads(PoseSource::Topic), (true, true, true));
    }

    #[test]
    fn the_outcome_counts_malformed_samples_by_topic() {
        use crate::inbox::DropKind;
        let mut inbox = Inbox::default();
        inbox.drop("/robot_2/pose", DropKind::Invalid, &"x");
        inbox.drop("/robot_2/density_patch", DropKind::Undecodable, &"x");
        inbox.drop("/robot_2/density_patch", DropKind::Invalid, &"y");
        inbox.drop("/robot_2/density_patch", DropKind::OutOfWindow, &"z");
        inbox.drop("/robot_3/pose", DropKind::Invalid, &"x");
        inbox.drop(topics::POSES, DropKind::Invalid, &"x");
        inbox.drop(topics::ASSIGNMENTS, DropKind::Undecodable, &"x");
        let mut c = core(HardwareFacts::default());
        c.out.commands = 7;
        let out = c.into_outcome(&inbox);
        assert_eq!((out.malformed_pose, out.malformed_patch, out.malformed_other, out.commands), (1, 2, 2, 7));
    }
}
