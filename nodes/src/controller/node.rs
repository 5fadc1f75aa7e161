//! The controller as a [`NodeCore`]: its inputs (the assignments, the density patch, the poses
//! its [`PoseSource`] names, the battery state), its outputs (`cmd_vel`, the controller status),
//! the staleness check's period, around [`ControllerCore`].

use super::core::{ControllerCore, ControllerOutcome, ControllerOutput, GainOverrides};
use super::PoseSource;
use crate::driver::{Check, Io, NodeCore, Out};
use crate::error::NodeError;
use crate::inbox::{DropKind, Inbox};
use crate::params::{as_f64, as_i64};
use crate::refusal::Refusal;
use crate::time::{earliest, Every, Moment};
use crate::topics;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment};
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
use coverage_msgs::sensor_msgs::BatteryState;
use ros2_client::ParameterValue;
use std::time::Duration;

pub enum ControllerInput {
    Assignment(Box<RegionAssignment>),
    Pose(PoseStamped),
    Poses(PoseArray),
    Patch(DensityPatch),
    Battery(BatteryState),
}

/// How often the staleness check runs for a limit: five times per limit, 5–100 ms apart.
pub fn stale_check_period(stale_after: Duration) -> Duration {
    (stale_after / 5).clamp(Duration::from_millis(5), Duration::from_millis(100))
}

/// Robot N's controller: [`ControllerCore`] and what it publishes.
pub struct ControllerNode {
    pub core: ControllerCore,
    robot: usize,
    pose_source: PoseSource,
    outs: Option<(Out<TwistStamped>, Out<ControllerStatus>)>,
    stale_check: Every,
    /// "Waiting for the assignment" every 5 s until it comes.
    waiting: Every,
}

impl ControllerNode {
    pub fn new(core: ControllerCore, robot: usize, pose_source: PoseSource) -> ControllerNode {
        let stale_check = Every::now(Moment::ZERO, stale_check_period(core.stale_after));
        ControllerNode {
            core,
            robot,
            pose_source,
            outs: None,
            stale_check,
            waiting: Every::starting(Moment::ZERO, Duration::from_secs(5)),
        }
    }

    fn send(&self, outs: Vec<ControllerOutput>, io: &mut Io<'_, ControllerInput>) {
        let Some((cmd, status)) = self.outs else { return };
        for o in outs {
            match o {
                ControllerOutput::Cmd(c) => io.publish(cmd, c),
                ControllerOutput::Status(s) => io.publish(status, s),
            }
        }
    }

    fn on_assignment(&mut self, a: RegionAssignment, io: &mut Io<'_, ControllerInput>) -> Vec<ControllerOutput> {
        let acc = match self.core.on_assignment(&a) {
            Err(e) => {
                io.fail(NodeError::Run(e.to_string()));
                return Vec::new();
            }
            Ok(None) => return Vec::new(),
            Ok(Some(acc)) => acc,
        };
        io.learn_plan(&a);
        io.learn("radius_m", ParameterValue::Double(acc.radius_m));
        io.learn("collision_distance_m", ParameterValue::Double(acc.params.cbf.collision_distance_m));
        io.learn("max_speed_mps", ParameterValue::Double(acc.params.cbf.max_speed_mps));
        if let Some(p) = self.core.params() {
            io.learn("approach_gain_per_s", ParameterValue::Double(p.approach_gain));
            io.learn("barrier_gain", ParameterValue::Double(p.cbf.barrier_gain));
        }
        self.core.after_assignment(io.now())
    }
}

impl NodeCore for ControllerNode {
    type Input = ControllerInput;
    type Refusal = Refusal;
    type Outcome = ControllerOutcome;

    fn start(&mut self, io: &mut Io<'_, ControllerInput>) {
        use ControllerInput as I;
        let r = self.robot;
        io.subscribe(topics::ASSIGNMENTS, 64, Check::Validate, |a| I::Assignment(Box::new(a)));
        if self.pose_source == PoseSource::Topic {
            io.subscribe(&topics::pose(r), 1, Check::Validate, I::Pose);
        }
        if matches!(self.pose_source, PoseSource::Swarm | PoseSource::Topic) {
            io.subscribe(topics::POSES, 1, Check::Validate, I::Poses);
        }
        io.subscribe(&topics::density_patch(r), 1, Check::Validate, I::Patch);
        // Batteries come with the plan; a robot on patch positions cannot fly home (it refuses
        // such a plan), so only the others listen to their battery.
        if self.pose_source != PoseSource::Patch {
            io.subscribe(&topics::battery_state(r), 1, Check::Validate, I::Battery);
        }
        self.outs = Some((io.advertise(&topics::cmd_vel(r), 1), io.advertise(&topics::controller_status(r), 1)));
        self.stale_check = Every::now(io.now(), self.stale_check.period);
        self.waiting = Every::starting(io.now(), self.waiting.period);
    }

    fn on_input(&mut self, input: ControllerInput, io: &mut Io<'_, ControllerInput>) -> Result<(), Refusal> {
        let now = io.now();
        let outs = match input {
            ControllerInput::Assignment(a) => self.on_assignment(*a, io),
            ControllerInput::Pose(p) => self.core.on_pose(&p, now)?,
            ControllerInput::Poses(p) => self.core.on_poses(&p, now)?,
            ControllerInput::Patch(m) => self.core.on_patch(&m, now)?,
            ControllerInput::Battery(m) => {
                self.core.on_battery(&m)?;
                Vec::new()
            }
        };
        self.send(outs, io);
        Ok(())
    }

    fn on_param(&mut self, name: &str, value: &ParameterValue, io: &mut Io<'_, ControllerInput>) {
        match (name, as_f64(value), as_i64(value)) {
            ("approach_gain_per_s", Some(x), _) => {
                self.core.set_gains(GainOverrides { approach_gain_per_s: Some(x), barrier_gain: None })
            }
            ("barrier_gain", Some(x), _) => {
                self.core.set_gains(GainOverrides { approach_gain_per_s: None, barrier_gain: Some(x) })
            }
            ("stale_after_ms", _, Some(ms)) => {
                self.core.stale_after = Duration::from_millis(ms.max(1) as u64);
                self.stale_check.reset(io.now(), stale_check_period(self.core.stale_after));
            }
            _ => {}
        }
    }

    fn next_wake(&self) -> Option<Moment> {
        earliest([Some(self.stale_check.next()), (!self.core.assigned()).then(|| self.waiting.next())])
    }

    fn on_wake(&mut self, io: &mut Io<'_, ControllerInput>) {
        let now = io.now();
        if self.stale_check.fire(now) {
            let outs = self.core.on_tick(now);
            self.send(outs, io);
        }
        if self.waiting.fire(now) && !self.core.assigned() {
            log::info!(
                "robot {}: waiting for its assignment on {} (is task_allocator running on this ROS_DOMAIN_ID?)",
                self.robot,
                topics::ASSIGNMENTS
            );
        }
    }

    fn finish(self, inbox: &Inbox) -> ControllerOutcome {
        let bad = |t: &str| inbox.dropped_of(t, DropKind::Undecodable) + inbox.dropped_of(t, DropKind::Invalid);
        let mut out = self.core.out;
        out.malformed_pose = bad(&topics::pose(self.robot));
        out.malformed_patch = bad(&topics::density_patch(self.robot));
        out.malformed_other = bad(topics::POSES) + bad(topics::ASSIGNMENTS);
        out
    }
}
