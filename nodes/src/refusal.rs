//! Why a node core refused a received sample: one enum for every core, so a warning names the
//! reason in the same words wherever it happens, and the inbox limits warnings by its
//! [`DropKind`].

use crate::conv::FRAME;
use crate::driver::Refused;
use crate::inbox::DropKind;
use crate::sim::gate::Gated;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::geometry_msgs::TwistStamped;

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("stamp {0:?} is not a step")]
    NotAStep(Time),
    #[error("frame_id '{0}' is not '{FRAME}'")]
    Frame(String),
    #[error("{got} poses, expected {expected}")]
    PoseCount { got: usize, expected: usize },
    #[error("robot_id {id} is not in 1..={n}")]
    RobotId { id: u32, n: usize },
    #[error("step {step} is outside the window of step {own} (at most {ahead} ahead)")]
    OutOfWindow { step: u64, own: u64, ahead: u64 },
    #[error("step {0} is beyond the raster's step range")]
    BeyondRaster(u64),
    #[error("command for step {step}, which is not published yet (now {now})")]
    FutureCommand { step: u64, now: u64 },
    #[error("from writer {writer} of node {node}, not {expected}")]
    ForeignWriter { writer: String, node: String, expected: String },
    #[error("from writer {writer}, which no ROS participant has announced as {expected}")]
    UnannouncedWriter { writer: String, expected: String },
    #[error("plan version {0}: its scenario, start, team, field, step or density model differs from the served plan's; ignored")]
    OtherRun(u32),
    #[error("region {region}: robot ids {ids:?} not ascending in 1..={n}")]
    RobotIds { region: u32, ids: Vec<u32>, n: usize },
    #[error("region {region}: {robots} robots in {regions} regions, the plan has {n} in {l}")]
    OtherTeam { region: u32, robots: u32, regions: u32, n: usize, l: usize },
    #[error("{0}")]
    Assignment(#[from] crate::assignment::AssignmentError),
    #[error("{0}")]
    Patch(#[from] crate::conv::PatchError),
    #[error("{0}; the targets are unchanged")]
    Map(#[from] crate::conv::MapError),
    #[error("{0}; the targets are unchanged")]
    Targets(#[from] coverage_core::adaptive::TargetsError),
    #[error("{0}")]
    Clock(#[from] crate::conv::ClockError),
    #[error("robot_id {got} is not {me}")]
    NotMine { got: u32, me: u32 },
    #[error("region_index {got} is not this robot's region {mine}")]
    OtherRegion { got: u32, mine: usize },
    #[error("{got} robot_positions, expected {expected}")]
    RobotPositions { got: usize, expected: usize },
    #[error("percentage is not a number")]
    Percentage,
    #[error("{0}")]
    Announcement(#[from] crate::sim::gate::InfoRefused),
    #[error("{0}")]
    OperatorState(#[from] crate::operator::StateMsgError),
}

impl Refused for Refusal {
    fn kind(&self) -> DropKind {
        match self {
            Refusal::OutOfWindow { .. } | Refusal::BeyondRaster(_) | Refusal::FutureCommand { .. } => {
                DropKind::OutOfWindow
            }
            Refusal::ForeignWriter { .. } | Refusal::UnannouncedWriter { .. } => DropKind::ForeignWriter,
            _ => DropKind::Invalid,
        }
    }
}

/// The gate's verdict as the backends count it (the gate itself knows nothing of refusals).
impl Gated {
    /// The command to take, or why robot `robot`'s sample is refused (the backend counts it on
    /// that robot's `cmd_vel`).
    pub fn into_result(self) -> (usize, Result<TwistStamped, Refusal>) {
        use crate::topics::controller_node;
        match self {
            Gated::Pass(i, m) => (i, Ok(m)),
            Gated::Foreign { robot, writer, node } => (
                robot,
                Err(Refusal::ForeignWriter { writer: writer.to_string(), node, expected: controller_node(robot + 1) }),
            ),
            Gated::Displaced { robot, writer } => (
                robot,
                Err(Refusal::UnannouncedWriter { writer: writer.to_string(), expected: controller_node(robot + 1) }),
            ),
        }
    }
}
