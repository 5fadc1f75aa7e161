//! The controller as a [`NodeCore`]: its inputs (the assignments, the density patch, the poses
//! its [`PoseSource`] names, the battery state), its outputs (`cmd_vel`, the controller status),
//! the staleness check's period, around [`ControllerCore`].

use super::core::{ControllerCore, ControllerOutcome, ControllerOutput};
use super::input::ControllerInput;
use super::live::{self, stale_check_period};
use crate::driver::{AssignmentWait, Check, Io, NodeCore, Out};
use crate::error::NodeError;
use crate::inbox::Inbox;
use crate::refusal::Refusal;
use crate::time::{earliest, Every, Moment};
use crate::topics;
use coverage_msgs::coverage_swarm_msgs::ControllerStatus;
use coverage_msgs::geometry_msgs::TwistStamped;
use ros2_client::ParameterValue;

/// Robot N's controller: [`ControllerCore`] and what it publishes.
pub struct ControllerNode {
    pub core: ControllerCore,
    outs: Option<(Out<TwistStamped>, Out<ControllerStatus>)>,
    stale_check: Every,
    waiting: AssignmentWait,
}

impl ControllerNode {
    pub fn new(core: ControllerCore) -> ControllerNode {
        let stale_check = Every::now(Moment::ZERO, stale_check_period(core.stale_after));
        let waiting = AssignmentWait::new(format!("robot {}", core.robot()));
        ControllerNode { core, outs: None, stale_check, waiting }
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
}

impl NodeCore for ControllerNode {
    type Input = ControllerInput;
    type Refusal = Refusal;
    type Outcome = ControllerOutcome;

    fn start(&mut self, io: &mut Io<'_, ControllerInput>) {
        use ControllerInput as I;
        let (r, src) = (self.core.robot() as usize, self.core.pose_source());
        io.subscribe(topics::ASSIGNMENTS, 64, Check::Validate, |a| I::Assignment(Box::new(a)));
        if src.reads_own_pose() {
            io.subscribe(&topics::pose(r), 1, Check::Validate, I::Pose);
        }
        if src.reads_swarm_poses() {
            io.subscribe(topics::POSES, 1, Check::Validate, I::Poses);
        }
        io.subscribe(&topics::density_patch(r), 1, Check::Validate, I::Patch);
        if src.reads_battery() {
            io.subscribe(&topics::battery_state(r), 1, Check::Validate, I::Battery);
        }
        self.outs = Some((io.advertise(&topics::cmd_vel(r), 1), io.advertise(&topics::controller_status(r), 1)));
        self.stale_check = Every::now(io.now(), self.stale_check.period);
        self.waiting.start(io.now());
    }

    fn on_input(&mut self, input: ControllerInput, io: &mut Io<'_, ControllerInput>) -> Result<(), Refusal> {
        let r = self.core.on_input(input, io.now())?;
        io.learn_all(r.learned);
        if let Some(e) = r.refused {
            io.fail(NodeError::Run(e.to_string()));
        }
        self.send(r.outputs, io);
        Ok(())
    }

    fn on_param(&mut self, name: &str, value: &ParameterValue, io: &mut Io<'_, ControllerInput>) {
        if let Some(period) = live::on_param(&mut self.core, name, value) {
            self.stale_check.reset(io.now(), period);
        }
    }

    fn next_wake(&self) -> Option<Moment> {
        earliest([Some(self.stale_check.next()), self.waiting.next(self.core.assigned())])
    }

    fn on_wake(&mut self, io: &mut Io<'_, ControllerInput>) {
        if self.stale_check.fire(io.now()) {
            let outs = self.core.on_tick(io.now());
            self.send(outs, io);
        }
        self.waiting.on_wake(io.now(), self.core.assigned());
    }

    fn finish(self, inbox: &Inbox) -> ControllerOutcome {
        self.core.into_outcome(inbox)
    }
}
