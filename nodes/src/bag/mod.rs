//! rosbag2 recordings (MCAP) of a run: the graph's topics as they go over the wire, in a bag
//! directory that Jazzy's `ros2 bag`, Foxglove, the `mcap` tools and `rosbags` open.
//!
//! - [`writer`]: the bag itself (no DDS): `metadata.yaml` and one MCAP file with the `ros2`
//!   profile, `ros2msg` schemas, `cdr` channels carrying `offered_qos_profiles` and
//!   `topic_type_hash`, a summary with statistics and the `rosbag2` metadata record.
//! - [`sorter`]: puts messages in a canonical order (log time = the message's sim-time stamp,
//!   then the step protocol's topic order) and drops re-sent duplicates, so a lockstep run gives
//!   the same bytes every time.
//! - [`sim_time`]: `/diagnostics` of a recorded lockstep run, on sim time and from the simulated
//!   state only.
//! - [`recorder`]: the DDS side, an in-process node that subscribes the recorded topics
//!   ([`run_bag_recorder`]); swarm_sim starts it with `--bag DIR`.
//! - [`headless`]: the same messages built from a headless run (`swarm experiment --bags`).
//! - [`read`]: reads a bag back into a run record (`swarm figures --bag`).

pub mod headless;
pub mod read;
pub mod recorder;
pub mod schema;
pub mod sim_time;
pub mod sorter;
pub mod writer;

pub use recorder::{run_bag_recorder, BagRecorderOptions, RecorderOutcome};
pub use writer::{BagError, BagWriter, TopicInfo};

use crate::topics;
use coverage_msgs::coverage_swarm_msgs::{RegionAssignment, RegionStatus};
use coverage_msgs::diagnostic_msgs::DiagnosticArray;
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
use coverage_msgs::nav_msgs::OccupancyGrid;
use coverage_msgs::rosgraph_msgs::Clock;
use coverage_msgs::sensor_msgs::BatteryState;
use coverage_msgs::RosMessage;

/// The types a bag of a run can hold.
pub const RECORDED_TYPES: &[&str] = &[
    RegionAssignment::TYPE_NAME,
    PoseArray::TYPE_NAME,
    Clock::TYPE_NAME,
    PoseStamped::TYPE_NAME,
    BatteryState::TYPE_NAME,
    RegionStatus::TYPE_NAME,
    TwistStamped::TYPE_NAME,
    DiagnosticArray::TYPE_NAME,
    OccupancyGrid::TYPE_NAME,
];

/// A recorded topic. The derived order is the order of a step's messages in the bag (the step
/// protocol's: assignments, poses, `/clock`, robot poses and batteries, region statuses,
/// commands, diagnostics, density grids), robots and regions in id order (0-based here).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Rec {
    Assignments,
    Poses,
    Clock,
    Pose(usize),
    Battery(usize),
    Status(usize),
    Cmd(usize),
    Diagnostics,
    Grid(usize),
}

impl Rec {
    /// The topic name.
    pub fn topic(self) -> String {
        match self {
            Rec::Assignments => topics::ASSIGNMENTS.into(),
            Rec::Poses => topics::POSES.into(),
            Rec::Clock => topics::CLOCK.into(),
            Rec::Pose(i) => topics::pose(i + 1),
            Rec::Battery(i) => topics::battery_state(i + 1),
            Rec::Status(j) => topics::region_status(j + 1),
            Rec::Cmd(i) => topics::cmd_vel(i + 1),
            Rec::Diagnostics => topics::DIAGNOSTICS.into(),
            Rec::Grid(j) => topics::density_grid(j + 1),
        }
    }

    /// The ROS type name.
    pub fn type_name(self) -> &'static str {
        match self {
            Rec::Assignments => RegionAssignment::TYPE_NAME,
            Rec::Poses => PoseArray::TYPE_NAME,
            Rec::Clock => Clock::TYPE_NAME,
            Rec::Pose(_) => PoseStamped::TYPE_NAME,
            Rec::Battery(_) => BatteryState::TYPE_NAME,
            Rec::Status(_) => RegionStatus::TYPE_NAME,
            Rec::Cmd(_) => TwistStamped::TYPE_NAME,
            Rec::Diagnostics => DiagnosticArray::TYPE_NAME,
            Rec::Grid(_) => OccupancyGrid::TYPE_NAME,
        }
    }

    /// Whether its messages come on a schedule the recorder knows (see [`Schedule`]); the
    /// others (assignments, density grids) are taken whenever they come.
    pub fn scheduled(self) -> bool {
        !matches!(self, Rec::Assignments | Rec::Grid(_))
    }

    /// The topic's entry for the bag: name, type and its writers' QoS (from the topic table).
    pub fn info(self, regions: usize) -> TopicInfo {
        let name = self.topic();
        TopicInfo { qos: topics::qos_of(&name, regions), name, type_name: self.type_name() }
    }
}

/// The recorded topics of a run of `n` robots and `l` regions, in bag order.
pub fn recorded(n: usize, l: usize, battery: bool) -> Vec<Rec> {
    let mut v = vec![Rec::Assignments, Rec::Poses, Rec::Clock];
    v.extend((0..n).map(Rec::Pose));
    if battery {
        v.extend((0..n).map(Rec::Battery));
    }
    v.extend((0..l).map(Rec::Status));
    v.extend((0..n).map(Rec::Cmd));
    v.push(Rec::Diagnostics);
    v.extend((0..l).map(Rec::Grid));
    v
}

/// Steps between two samples of a rate of sim time (at least 1); None for a rate of 0 (off).
pub fn every_steps(rate_hz: f64, dt_s: f64) -> Option<u64> {
    (rate_hz.is_finite() && rate_hz > 0.0 && dt_s > 0.0).then(|| ((1.0 / (rate_hz * dt_s)).round() as u64).max(1))
}

/// Which messages a lockstep run of a plan sends at step k (0..=`steps`), per scheduled topic.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Schedule {
    pub robots: usize,
    pub regions: usize,
    /// The final step (the run's length in steps).
    pub steps: u64,
    /// `/clock` at multiples of this.
    pub clock_every: u64,
    /// `/region_J/status` at multiples of this (the record interval).
    pub status_every: u64,
    /// `/diagnostics` at multiples of this and at the final step; None: off.
    pub diagnostics_every: Option<u64>,
    /// `/robot_N/battery_state` at multiples of this; None: no batteries.
    pub battery_every: Option<u64>,
}

impl Schedule {
    /// Whether `rec` has a message at step k.
    pub fn expects(&self, rec: Rec, k: u64) -> bool {
        if k > self.steps {
            return false;
        }
        match rec {
            Rec::Poses | Rec::Pose(_) => true,
            Rec::Clock => k.is_multiple_of(self.clock_every.max(1)),
            Rec::Battery(_) => self.battery_every.is_some_and(|e| k.is_multiple_of(e)),
            Rec::Status(_) => k.is_multiple_of(self.status_every.max(1)),
            // The final step's poses are answered too (its command is never applied).
            Rec::Cmd(_) => true,
            Rec::Diagnostics => self.diagnostics_every.is_some_and(|e| k.is_multiple_of(e) || k == self.steps),
            Rec::Assignments | Rec::Grid(_) => false,
        }
    }

    /// How many scheduled messages step k has.
    pub fn count(&self, k: u64, recs: &[Rec]) -> usize {
        recs.iter().filter(|r| self.expects(**r, k)).count()
    }
}
