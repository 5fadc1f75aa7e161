//! One driver for every node. A node's logic is a [`NodeCore`]: it declares its inputs and
//! outputs through [`Io`] when it starts (and later, as it learns the plan), reacts to inputs,
//! parameter changes and its own wake-ups, and says when it is done; time enters only as
//! [`Io::now`]. [`drive`] wires a core to ros2-client: the node with its parameter services,
//! the subscriptions (every sample through one decode → `validate()` → rate-limited drop path,
//! [`crate::inbox`]), the publishers, the clock (wall time, or `/clock` with `use_sim_time`),
//! shutdown in the documented order.
//!
//! A node's own shell is then its options, its parameter table and a [`NodeDecl`]; its core is
//! unit-tested with [`testing::TestBackend`], no DDS involved. What several shells do alike
//! (declaring the parameters, waiting for the assignment, counting malformed samples) is in
//! [`glue`] once.

pub mod endpoint;
pub mod glue;
pub mod io;
pub mod testing;

pub use glue::{declare_params, malformed, AssignmentWait, OutMap};
pub use io::{CallId, Check, ClientId, InputId, Io, Out, Refused, TopicKind};

use self::endpoint::{
    Drain, Dropped, ErasedClient, ErasedPub, ErasedServer, MakeClient, MakePublisher, MakeServer, MakeSubscription,
    PolledSubscription, Received,
};
use self::io::Backend;
use crate::error::NodeError;
use crate::inbox::Inbox;
use crate::params::ParamTable;
use crate::ros::{fuse_shutdown, RosNode};
use crate::time::Moment;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::rosgraph_msgs::Clock;
use futures::stream::{AbortHandle, Abortable, BoxStream, SelectAll, StreamExt};
use ros2_client::{Context, ParameterValue};
use std::any::Any;
use std::collections::BTreeMap;
use std::future::Future;

/// A node's logic, without I/O.
pub trait NodeCore {
    /// One received sample, as the core's own enum of its inputs.
    type Input: Send + 'static;
    /// Why a sample was refused (the warning's reason and its kind).
    type Refusal: Refused;
    /// What a run of the node produced.
    type Outcome;

    /// At start: subscribe and advertise what the node needs before any input.
    fn start(&mut self, io: &mut Io<'_, Self::Input>);

    /// A sample that passed its check ([`Check`]).
    fn on_input(&mut self, input: Self::Input, io: &mut Io<'_, Self::Input>) -> Result<(), Self::Refusal>;

    /// A live parameter's accepted new value.
    fn on_param(&mut self, _name: &str, _value: &ParameterValue, _io: &mut Io<'_, Self::Input>) {}

    /// When the core wants [`NodeCore::on_wake`] next (None: only inputs wake it).
    fn next_wake(&self) -> Option<Moment> {
        None
    }

    /// The clock reached [`NodeCore::next_wake`].
    fn on_wake(&mut self, _io: &mut Io<'_, Self::Input>) {}

    /// After the node stopped (shutdown, [`Io::stop`] or a failure): what it produced.
    /// `inbox` holds the counts of the samples dropped before they reached the core.
    fn finish(self, inbox: &Inbox) -> Self::Outcome;
}

/// Where a node's time comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeSource {
    /// Wall time since the node started.
    Wall,
    /// The latest `/clock` sample (`use_sim_time`); the core starts at the first one.
    SimClock,
}

/// What the driver needs besides the core: the node's name, its parameters and its clock.
pub struct NodeDecl {
    pub namespace: String,
    pub name: String,
    pub params: ParamTable,
    pub time: TimeSource,
}

impl NodeDecl {
    /// `ros` (the `--ros-args` of the command line) decides the name when it remaps it, and the
    /// clock (`use_sim_time`).
    pub fn new(ros: &crate::cli::RosArgs, (ns, name): (String, String), params: ParamTable) -> NodeDecl {
        let (namespace, name) = ros.node_name(&ns, &name);
        let time = if ros.use_sim_time { TimeSource::SimClock } else { TimeSource::Wall };
        NodeDecl { namespace, name, params, time }
    }

    /// On wall time whatever `use_sim_time` says (a node that is the `/clock` source).
    pub fn on_wall_time(mut self) -> NodeDecl {
        self.time = TimeSource::Wall;
        self
    }
}

/// The driver's backend: the node, its endpoints and the inbox.
struct DdsBackend<'c, In> {
    ctx: &'c Context,
    node: RosNode,
    params: ParamTable,
    pubs: Vec<Option<Box<dyn ErasedPub>>>,
    clients: Vec<Option<Box<dyn ErasedClient>>>,
    servers: Vec<Option<Box<dyn ErasedServer>>>,
    /// Input id → its topic (for drop warnings), whether it is still subscribed.
    topics: Vec<(String, Option<AbortHandle>)>,
    streams: SelectAll<BoxStream<'static, (InputId, Received<In>)>>,
    polled: BTreeMap<InputId, Box<dyn Drain<In>>>,
    inbox: Inbox,
    stop: Option<Result<(), NodeError>>,
}

impl<In: Send + 'static> DdsBackend<'_, In> {
    fn fail(&mut self, e: NodeError) {
        if !matches!(self.stop, Some(Err(_))) {
            self.stop = Some(Err(e));
        }
    }
}

impl<In: Send + 'static> Backend<In> for DdsBackend<'_, In> {
    fn advertise(&mut self, make: Box<dyn MakePublisher>) -> usize {
        let id = self.pubs.len();
        match make.create(&mut self.node) {
            Ok(p) => self.pubs.push(Some(p)),
            Err(e) => {
                self.pubs.push(None);
                self.fail(e);
            }
        }
        id
    }

    fn subscribe(&mut self, make: Box<dyn MakeSubscription<In>>) -> InputId {
        let id = InputId(self.topics.len());
        let topic = make.topic().to_owned();
        match make.create(&mut self.node, self.ctx, id) {
            Ok(s) => {
                let (handle, reg) = AbortHandle::new_pair();
                self.streams.push(Abortable::new(s, reg).boxed());
                self.topics.push((topic, Some(handle)));
            }
            Err(e) => {
                self.topics.push((topic, None));
                self.fail(e);
            }
        }
        id
    }

    fn subscribe_polled(&mut self, make: Box<dyn PolledSubscription<In>>) -> InputId {
        let id = InputId(self.topics.len());
        self.topics.push((make.topic().to_owned(), None));
        match make.create(&mut self.node, self.ctx) {
            Ok(d) => {
                self.polled.insert(id, d);
            }
            Err(e) => self.fail(e),
        }
        id
    }

    fn unsubscribe(&mut self, id: InputId) {
        if let Some((_, h)) = self.topics.get_mut(id.0) {
            if let Some(h) = h.take() {
                h.abort();
            }
        }
        self.polled.remove(&id);
    }

    fn client(&mut self, make: Box<dyn MakeClient>) -> usize {
        let id = self.clients.len();
        match make.create(&mut self.node) {
            Ok(c) => self.clients.push(Some(c)),
            Err(e) => {
                self.clients.push(None);
                self.fail(e);
            }
        }
        id
    }

    fn call(&mut self, client: usize, req: &mut dyn Any) -> bool {
        match self.clients.get(client) {
            Some(Some(c)) => c.call(req),
            _ => false,
        }
    }

    fn serve(&mut self, make: Box<dyn MakeServer<In>>) -> InputId {
        let id = InputId(self.topics.len());
        let name = make.service().to_owned();
        match make.create(&mut self.node, id, self.servers.len()) {
            Ok((server, s)) => {
                let (handle, reg) = AbortHandle::new_pair();
                self.streams.push(Abortable::new(s, reg).boxed());
                self.topics.push((name, Some(handle)));
                self.servers.push(Some(server));
            }
            Err(e) => {
                self.topics.push((name, None));
                self.servers.push(None);
                self.fail(e);
            }
        }
        id
    }

    fn respond(&mut self, call: CallId, resp: Box<dyn Any + Send>) -> bool {
        match self.servers.get(call.server) {
            Some(Some(s)) => s.respond(call.request, resp),
            _ => false,
        }
    }

    fn publish(&mut self, out: usize, msg: &mut dyn Any) {
        if let Some(Some(p)) = self.pubs.get(out) {
            p.publish(msg);
        }
    }

    fn drain(&mut self, id: InputId, max: usize) -> Vec<In> {
        match (self.polled.get(&id), self.topics.get(id.0)) {
            (Some(d), Some((topic, _))) => d.drain(max, topic, &mut self.inbox),
            _ => Vec::new(),
        }
    }

    fn learn(&mut self, name: &str, value: ParameterValue) {
        self.params.learn(&self.node.node, name, value);
    }

    fn subscription_count(&self, topic: &str) -> usize {
        self.node.node.subscription_count(topic)
    }

    fn publisher_count(&self, topic: &str) -> usize {
        self.node.node.publisher_count(topic)
    }

    fn stop(&mut self, result: Result<(), NodeError>) {
        match result {
            Ok(()) => {
                self.stop.get_or_insert(Ok(()));
            }
            Err(e) => self.fail(e),
        }
    }

    fn progress(&mut self, line: String) {
        eprintln!("{line}");
    }

    fn dropped(&self, kind: Option<crate::inbox::DropKind>) -> u64 {
        kind.map_or(self.inbox.dropped(), |k| self.inbox.dropped_of_kind(k))
    }

    fn drop(&mut self, topic: &str, kind: crate::inbox::DropKind, why: &str) {
        self.inbox.drop(topic, kind, &why);
    }
}

/// The node's clock as the driver keeps it.
struct DriverClock {
    source: TimeSource,
    wall_origin: tokio::time::Instant,
    /// The latest `/clock` sample (sim time).
    sim: Option<Moment>,
    sim_stamp: Time,
}

impl DriverClock {
    fn now(&self) -> Moment {
        match self.source {
            TimeSource::Wall => Moment::from_origin(self.wall_origin.elapsed()),
            TimeSource::SimClock => self.sim.unwrap_or(Moment::ZERO),
        }
    }

    fn stamp(&self) -> Time {
        match self.source {
            TimeSource::Wall => crate::ros::wall_now(),
            TimeSource::SimClock => self.sim_stamp,
        }
    }

    fn io<'a, In: Send + 'static>(&self, be: &'a mut dyn Backend<In>) -> Io<'a, In> {
        Io::new(self.now(), self.stamp(), be)
    }

    fn on_clock(&mut self, c: &Clock) {
        self.sim = Some(clock_moment(c));
        self.sim_stamp = c.clock;
    }
}

fn clock_moment(c: &Clock) -> Moment {
    let ns = c.clock.to_nanos().max(0) as u64;
    Moment::from_origin(std::time::Duration::from_nanos(ns))
}

/// Runs `core` as the node `decl` on `ctx` until it stops or `shutdown` completes.
pub async fn drive<C: NodeCore>(
    ctx: &Context,
    decl: NodeDecl,
    mut core: C,
    shutdown: impl Future<Output = ()>,
) -> Result<C::Outcome, NodeError> {
    let mut shutdown = fuse_shutdown(shutdown);
    let (node, mut param_rx) = RosNode::with_params(ctx, &decl.namespace, &decl.name, &decl.params)?;
    let mut be = DdsBackend {
        ctx,
        node,
        params: decl.params,
        pubs: Vec::new(),
        clients: Vec::new(),
        servers: Vec::new(),
        topics: Vec::new(),
        streams: SelectAll::new(),
        polled: BTreeMap::new(),
        inbox: Inbox::default(),
        stop: None,
    };
    let mut clock =
        DriverClock { source: decl.time, wall_origin: tokio::time::Instant::now(), sim: None, sim_stamp: Time::ZERO };
    let clock_sub = match decl.time {
        TimeSource::Wall => None,
        TimeSource::SimClock => {
            Some(be.node.subscription::<Clock>(crate::topics::CLOCK, &crate::topics::qos_of(crate::topics::CLOCK, 1))?)
        }
    };
    let mut clock_stream = match &clock_sub {
        Some(s) => s.async_stream().boxed(),
        None => futures::stream::pending().boxed(),
    };
    let mut stopped = false;
    if clock.source == TimeSource::SimClock {
        log::info!("use_sim_time: waiting for {}", crate::topics::CLOCK);
        loop {
            tokio::select! {
                _ = &mut shutdown => { stopped = true; break }
                Some(r) = clock_stream.next() => if let Ok((c, _)) = r { clock.on_clock(&c); break },
            }
        }
    }
    if !stopped {
        core.start(&mut clock.io(&mut be));
    }
    while !stopped && be.stop.is_none() {
        let wake = core.next_wake();
        let wall_wake = match (clock.source, wake) {
            (TimeSource::Wall, Some(w)) => clock.wall_origin.checked_add(w.since_origin()),
            _ => None,
        };
        tokio::select! {
            biased;
            _ = &mut shutdown => stopped = true,
            Some(u) = param_rx.recv() => core.on_param(&u.name, &u.value, &mut clock.io(&mut be)),
            Some((id, r)) = be.streams.next() => {
                let mut io = clock.io(&mut be);
                let refused = match r {
                    Ok(input) => core.on_input(input, &mut io).err().map(|e| Dropped { kind: e.kind(), reason: e.to_string() }),
                    Err(drop) => Some(drop),
                };
                if let Some(d) = refused {
                    let topic = be.topics.get(id.0).map_or("?", |t| t.0.as_str());
                    be.inbox.drop(topic, d.kind, &d.reason);
                }
            }
            _ = tokio::time::sleep_until(wall_wake.unwrap_or_else(tokio::time::Instant::now)), if wall_wake.is_some() => {
                core.on_wake(&mut clock.io(&mut be));
            }
            Some(r) = clock_stream.next() => match r {
                Ok((c, _)) => {
                    clock.on_clock(&c);
                    if wake.is_some_and(|w| w <= clock.now()) {
                        core.on_wake(&mut clock.io(&mut be));
                    }
                }
                Err(e) => be.inbox.drop(crate::topics::CLOCK, crate::inbox::DropKind::Undecodable, &format!("{e:?}")),
            },
        }
    }
    let result = be.stop.take().unwrap_or(Ok(()));
    let outcome = core.finish(&be.inbox);
    drop(clock_stream);
    drop(clock_sub);
    let DdsBackend { node, pubs, clients, servers, streams, polled, .. } = be;
    drop(streams);
    drop(polled);
    drop(pubs);
    drop(clients);
    drop(servers);
    node.shutdown().await;
    result.map(|()| outcome)
}
