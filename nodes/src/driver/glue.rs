//! What the node shells share besides [`Io`](super::Io): declaring the parameter table, the
//! reminder of a node waiting for its assignment, and the malformed-sample counts of an outcome.

use super::{Io, Out};
use crate::cli::RosArgs;
use crate::error::NodeError;
use crate::inbox::{DropKind, Inbox};
use crate::params::{ParamSpec, ParamTable};
use crate::time::{Every, Moment};
use crate::topics;
use coverage_msgs::RosMessage;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Debug;
use std::time::Duration;

/// A node's parameter table: `specs` with `use_sim_time`, then the `-p name:=value` overrides of
/// its command line (checked against each spec's rule).
pub fn declare_params(specs: Vec<ParamSpec>, ros: &RosArgs) -> Result<ParamTable, NodeError> {
    let mut t = ParamTable::new(specs, ros.use_sim_time);
    t.apply_overrides(&ros.params)?;
    Ok(t)
}

/// Samples dropped because they did not decode or were invalid (validated or refused by the
/// core): on `topic`, or on every topic (None).
pub fn malformed(inbox: &Inbox, topic: Option<&str>) -> u64 {
    let of = |kind| topic.map_or_else(|| inbox.dropped_of_kind(kind), |t| inbox.dropped_of(t, kind));
    of(DropKind::Undecodable) + of(DropKind::Invalid)
}

/// Publishers of one message type, one per robot (or region) id (1-based), advertised as the
/// ids become known (a density server learns its robots from its assignment).
pub struct OutMap<M> {
    topic: fn(usize) -> String,
    outs: BTreeMap<u32, Out<M>>,
}

impl<M: RosMessage + Serialize + Debug + Send + 'static> OutMap<M> {
    /// Publishers of `topic(id)`.
    pub fn new(topic: fn(usize) -> String) -> OutMap<M> {
        OutMap { topic, outs: BTreeMap::new() }
    }

    /// Advertises the topics of the `ids` not advertised yet.
    pub fn advertise<In: Send + 'static>(
        &mut self,
        ids: impl IntoIterator<Item = u32>,
        depth: usize,
        io: &mut Io<'_, In>,
    ) {
        for id in ids {
            self.outs.entry(id).or_insert_with(|| io.advertise(&(self.topic)(id as usize), depth));
        }
    }

    /// Publishes each (id, message) on its id's topic; one of an id not advertised is not sent.
    pub fn publish<In: Send + 'static>(&self, msgs: impl IntoIterator<Item = (u32, M)>, io: &mut Io<'_, In>) {
        for (id, m) in msgs {
            if let Some(&o) = self.outs.get(&id) {
                io.publish(o, m);
            }
        }
    }
}

/// How often [`AssignmentWait`] says it is still waiting.
pub const WAITING_EVERY: Duration = Duration::from_secs(5);

/// "Waiting for its assignment" every [`WAITING_EVERY`] until the assignment comes: the reminder
/// of a node (a controller, a density server) that does nothing before the allocator's plan.
#[derive(Clone, Debug)]
pub struct AssignmentWait {
    /// Who waits, as the line starts ("robot 3", "region 2").
    who: String,
    every: Every,
}

impl AssignmentWait {
    pub fn new(who: String) -> AssignmentWait {
        AssignmentWait { who, every: Every::starting(Moment::ZERO, WAITING_EVERY) }
    }

    /// The first reminder one period after `now` (the node's start).
    pub fn start(&mut self, now: Moment) {
        self.every = Every::starting(now, WAITING_EVERY);
    }

    /// When the next reminder is due (None once `assigned`).
    pub fn next(&self, assigned: bool) -> Option<Moment> {
        (!assigned).then(|| self.every.next())
    }

    /// At a wake-up: the reminder, if due and still not `assigned` (also logged).
    pub fn on_wake(&mut self, now: Moment, assigned: bool) -> Option<String> {
        let line = (self.every.fire(now) && !assigned).then(|| self.line())?;
        log::info!("{line}");
        Some(line)
    }

    fn line(&self) -> String {
        format!(
            "{}: waiting for its assignment on {} (is task_allocator running on this ROS_DOMAIN_ID?)",
            self.who,
            topics::ASSIGNMENTS
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reminder_comes_every_period_until_the_assignment() {
        let at = |s: u64| Moment::ZERO + Duration::from_secs(s);
        let mut w = AssignmentWait::new("robot 3".into());
        w.start(at(10));
        assert_eq!(w.next(false), Some(at(15)));
        assert_eq!(w.next(true), None);
        assert_eq!(w.on_wake(at(14), false), None, "not due yet");
        let line = w.on_wake(at(15), false).expect("due");
        assert_eq!(
            line,
            "robot 3: waiting for its assignment on /swarm/region_assignments \
             (is task_allocator running on this ROS_DOMAIN_ID?)"
        );
        assert_eq!(w.next(false), Some(at(20)));
        assert_eq!(w.on_wake(at(20), true), None, "assigned: silent");
    }

    #[test]
    fn malformed_counts_undecodable_and_invalid_only() {
        let mut inbox = Inbox::default();
        inbox.drop("/a", DropKind::Undecodable, &"x");
        inbox.drop("/a", DropKind::Invalid, &"y");
        inbox.drop("/a", DropKind::OutOfWindow, &"z");
        inbox.drop("/b", DropKind::Invalid, &"w");
        assert_eq!(malformed(&inbox, Some("/a")), 2);
        assert_eq!(malformed(&inbox, Some("/b")), 1);
        assert_eq!(malformed(&inbox, Some("/c")), 0);
        assert_eq!(malformed(&inbox, None), 3);
    }

    #[test]
    fn declared_params_take_the_command_lines_overrides() {
        use ros2_client::ParameterValue;
        let specs = || vec![ParamSpec::fixed("n", ParameterValue::Integer(1), "a number")];
        let ros = RosArgs { params: vec![("n".into(), "4".into())], ..RosArgs::default() };
        let t = declare_params(specs(), &ros).unwrap();
        assert_eq!(t.value("n"), Some(&ParameterValue::Integer(4)));
        let bad = RosArgs { params: vec![("n".into(), "four".into())], ..RosArgs::default() };
        assert!(declare_params(specs(), &bad).is_err());
    }

    #[test]
    fn an_out_map_advertises_each_id_once_and_publishes_only_to_known_ids() {
        use super::super::testing::TestBackend;
        use coverage_msgs::builtin_interfaces::Time;
        use coverage_msgs::rosgraph_msgs::Clock;
        let mut be = TestBackend::<()>::default();
        let mut io = Io::new(Moment::ZERO, Time::ZERO, &mut be);
        let mut m = OutMap::<Clock>::new(topics::pose);
        m.advertise([2, 1], 1, &mut io);
        m.advertise([2, 3], 1, &mut io);
        let c = |s| Clock { clock: Time { sec: s, nanosec: 0 } };
        m.publish([(3, c(3)), (9, c(9)), (1, c(1))], &mut io);
        assert_eq!(be.outputs, ["/robot_2/pose", "/robot_1/pose", "/robot_3/pose"]);
        assert_eq!(be.topics_published(), ["/robot_3/pose", "/robot_1/pose"]);
    }
}
