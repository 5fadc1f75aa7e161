//! What a node core sees of the world: [`Io`], handed to every callback of a
//! [`NodeCore`](super::NodeCore). Through it the core subscribes and advertises topics (by name:
//! the QoS comes from the topic table), publishes, learns parameter values and stops; it reads the
//! time it is called at. Nothing here is DDS: the driver ([`super::drive`]) implements
//! [`Backend`] over ros2-client, and [`super::testing::TestBackend`] over plain vectors for unit
//! tests.

use super::endpoint::{
    ErrorReply, MakeClient, MakePublisher, MakeServer, MakeSubscription, PolledSubscription, TypedClient, TypedPub,
    TypedServer, TypedSub,
};
use crate::error::NodeError;
use crate::inbox::DropKind;
use crate::time::Moment;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::rmw_dds_common::Gid;
use coverage_msgs::{RosMessage, RosService, Validate};
use ros2_client::ParameterValue;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::any::Any;
use std::fmt::{Debug, Display};
use std::marker::PhantomData;

/// A core's handle on one of its publishers.
pub struct Out<M> {
    id: usize,
    _m: PhantomData<fn(M)>,
}

impl<M> Clone for Out<M> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<M> Copy for Out<M> {}
impl<M> Debug for Out<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Out({})", self.id)
    }
}

impl<M> Out<M> {
    pub(crate) fn new(id: usize) -> Out<M> {
        Out { id, _m: PhantomData }
    }
    pub fn id(self) -> usize {
        self.id
    }
}

/// A core's handle on one of its service clients (request type `Req`).
pub struct ClientId<Req> {
    id: usize,
    _m: PhantomData<fn(Req)>,
}

impl<Req> Clone for ClientId<Req> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<Req> Copy for ClientId<Req> {}
impl<Req> Debug for ClientId<Req> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ClientId({})", self.id)
    }
}

/// One request received by a service server of the core: answer it with [`Io::respond`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CallId {
    /// The server's index in the backend.
    pub(crate) server: usize,
    /// The client's request id (on DDS; a backend without DDS numbers its calls).
    pub(crate) request: ros2_client::RmwRequestId,
}

/// A core's handle on one of its subscriptions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct InputId(pub usize);

/// Why a core refused a sample: its kind (what the inbox limits warnings by) and, through
/// `Display`, the reason the warning names.
pub trait Refused: Display {
    fn kind(&self) -> DropKind;
}

/// How a received sample is checked before the core sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Check {
    /// Decoded and `validate()`d: a sample that fails is dropped, counted and warned about.
    Validate,
    /// Decoded only: the core checks it itself (the simulator turns a non-finite command into
    /// a zero command for its step instead of dropping it).
    DecodeOnly,
}

/// Where a topic lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TopicKind {
    /// A ROS topic (`/name` is the DDS topic `rt/name`).
    Ros,
    /// A plain DDS topic with this exact name (`ros_discovery_info`).
    Dds,
}

/// The driver's side of [`Io`]: endpoint bookkeeping, the wire and the parameter services.
pub trait Backend<In> {
    fn advertise(&mut self, make: Box<dyn MakePublisher>) -> usize;
    fn subscribe(&mut self, make: Box<dyn MakeSubscription<In>>) -> InputId;
    fn subscribe_polled(&mut self, make: Box<dyn PolledSubscription<In>>) -> InputId;
    fn unsubscribe(&mut self, id: InputId);
    /// A service client; its id.
    fn client(&mut self, make: Box<dyn MakeClient>) -> usize;
    /// `req` is an `Option<Req>` of the client's request type; false if it was not sent.
    fn call(&mut self, client: usize, req: &mut dyn Any) -> bool;
    /// A service server: its requests arrive as inputs of the returned id.
    fn serve(&mut self, make: Box<dyn MakeServer<In>>) -> InputId;
    /// `resp` is a boxed response of the call's service type; false if it was not sent.
    fn respond(&mut self, call: CallId, resp: Box<dyn Any + Send>) -> bool;
    /// `msg` is an `Option<M>` of the output's type: the backend takes the message out of it.
    fn publish(&mut self, out: usize, msg: &mut dyn Any);
    /// At most `max` samples received on a polled subscription since the last drain (invalid
    /// ones counted and warned about, not returned).
    fn drain(&mut self, id: InputId, max: usize) -> Vec<In>;
    /// A read-only parameter's value learned after start (`ros2 param get` shows it).
    fn learn(&mut self, name: &str, value: ParameterValue);
    /// Readers of `topic` discovered on the domain (from the participant's discovery data).
    fn subscription_count(&self, topic: &str) -> usize;
    /// Writers of `topic` discovered on the domain.
    fn publisher_count(&self, topic: &str) -> usize;
    /// Ends the node after this callback: `Ok` a finished run, `Err` a failure.
    fn stop(&mut self, result: Result<(), NodeError>);
    /// A progress line for the operator's terminal (stderr).
    fn progress(&mut self, line: String);
    /// Samples dropped before they reached the core, of `kind` (None: of every kind).
    fn dropped(&self, kind: Option<DropKind>) -> u64;
    /// Counts a sample of `topic` the core refused (beside the one its callback returns).
    fn drop(&mut self, topic: &str, kind: DropKind, why: &str);
}

/// The world as a core sees it during one callback.
pub struct Io<'a, In> {
    now: Moment,
    stamp: Time,
    backend: &'a mut dyn Backend<In>,
}

impl<'a, In: Send + 'static> Io<'a, In> {
    pub fn new(now: Moment, stamp: Time, backend: &'a mut dyn Backend<In>) -> Io<'a, In> {
        Io { now, stamp, backend }
    }

    /// The node's clock at this callback (wall time since the node started, or `/clock` with
    /// `use_sim_time`).
    pub fn now(&self) -> Moment {
        self.now
    }

    /// The ROS stamp of "now" for messages not tied to a simulation step: the system time, or
    /// the latest `/clock` with `use_sim_time`.
    pub fn stamp(&self) -> Time {
        self.stamp
    }

    /// A publisher of `topic` with the topic table's QoS (`depth`: the history of a latched
    /// topic, e.g. ℓ for the assignments). A failure to create it ends the node with the error.
    pub fn advertise<M>(&mut self, topic: &str, depth: usize) -> Out<M>
    where
        M: RosMessage + Serialize + Debug + Send + 'static,
    {
        Out::new(self.backend.advertise(Box::new(TypedPub::<M>::new(topic, crate::topics::qos_of(topic, depth)))))
    }

    /// A publisher of `topic` with the QoS of the table's entry `like` (a topic whose name the
    /// table cannot pattern-match, e.g. under a Crazyflie's own namespace).
    pub fn advertise_like<M>(&mut self, topic: &str, like: &str, depth: usize) -> Out<M>
    where
        M: RosMessage + Serialize + Debug + Send + 'static,
    {
        Out::new(self.backend.advertise(Box::new(TypedPub::<M>::new(topic, crate::topics::qos_of(like, depth)))))
    }

    /// A subscription of `topic` with the QoS of the table's entry `like` (see
    /// [`Io::advertise_like`]).
    pub fn subscribe_like<M>(
        &mut self,
        topic: &str,
        like: &str,
        depth: usize,
        check: Check,
        f: impl Fn(M) -> In + Send + Sync + 'static,
    ) -> InputId
    where
        M: RosMessage + DeserializeOwned + Validate + Send + Sync + 'static,
    {
        let qos = crate::topics::qos_of(like, depth);
        self.backend.subscribe(Box::new(TypedSub::new(topic, qos, TopicKind::Ros, check, move |m, _| f(m))))
    }

    /// A client of the service `name` of type `package/srv/type_name` (requests `Req`, replies
    /// `Resp`, which are not read).
    pub fn client<Req, Resp>(&mut self, name: &str, package: &'static str, type_name: &'static str) -> ClientId<Req>
    where
        Req: Serialize + DeserializeOwned + Clone + Send + 'static,
        Resp: Serialize + DeserializeOwned + Send + 'static,
    {
        let id = self.backend.client(Box::new(TypedClient::<Req, Resp>::new(name, package, type_name)));
        ClientId { id, _m: PhantomData }
    }

    /// Sends a request; false if it could not be written (the backend warns).
    pub fn call<Req: 'static>(&mut self, client: ClientId<Req>, req: Req) -> bool {
        let mut slot = Some(req);
        self.backend.call(client.id, &mut slot)
    }

    /// A server of the service `name` of type `S` (`crate::qos::service()`, ros2-client's
    /// enhanced service mapping, what rclpy on Fast DDS uses). Each request goes through the
    /// same path as a topic sample: one that does not decode is dropped and counted; one that
    /// fails `validate()` is dropped, counted and answered with the type's error reply
    /// ([`ErrorReply`]); the rest becomes the core's input `f(call, request)`, which the core
    /// answers with [`Io::respond`] (in that callback or later).
    pub fn serve<S>(&mut self, name: &str, f: impl Fn(CallId, S::Request) -> In + Send + Sync + 'static) -> InputId
    where
        S: RosService + 'static,
        S::Request: Validate + Send + Sync + 'static,
        S::Response: ErrorReply + Send + Sync + 'static,
        ros2_client::Server<super::endpoint::Wire<S::Request>, super::endpoint::Wire<S::Response>>: Send + Sync,
    {
        self.backend.serve(Box::new(TypedServer::<S, _>::new(name, f)))
    }

    /// Answers a request received by a server of type `S`; false if it could not be sent (the
    /// backend warns).
    pub fn respond<S>(&mut self, call: CallId, resp: S::Response) -> bool
    where
        S: RosService,
        S::Response: Send + 'static,
    {
        self.backend.respond(call, Box::new(resp))
    }

    /// A subscription of `topic` with the topic table's QoS; each sample, checked by `check`,
    /// becomes the core's input `f(m)`.
    pub fn subscribe<M>(
        &mut self,
        topic: &str,
        depth: usize,
        check: Check,
        f: impl Fn(M) -> In + Send + Sync + 'static,
    ) -> InputId
    where
        M: RosMessage + DeserializeOwned + Validate + Send + Sync + 'static,
    {
        let qos = crate::topics::qos_of(topic, depth);
        self.backend.subscribe(Box::new(TypedSub::new(topic, qos, TopicKind::Ros, check, move |m, _| f(m))))
    }

    /// One [`Io::subscribe`] per robot or region: `topic(k)` for k = 1..=`count` (topic names
    /// count from 1), each sample the core's input `f(k - 1, m)` (the index counts from 0, as
    /// coverage-core does).
    pub fn subscribe_each<M>(
        &mut self,
        count: usize,
        topic: impl Fn(usize) -> String,
        depth: usize,
        check: Check,
        f: impl Fn(usize, M) -> In + Clone + Send + Sync + 'static,
    ) -> Vec<InputId>
    where
        M: RosMessage + DeserializeOwned + Validate + Send + Sync + 'static,
    {
        (0..count)
            .map(|i| {
                let f = f.clone();
                self.subscribe(&topic(i + 1), depth, check, move |m| f(i, m))
            })
            .collect()
    }

    /// As [`Io::subscribe`], the input also carries the GID of the writer that sent it.
    pub fn subscribe_with_writer<M>(
        &mut self,
        topic: &str,
        depth: usize,
        kind: TopicKind,
        check: Check,
        f: impl Fn(M, Gid) -> In + Send + Sync + 'static,
    ) -> InputId
    where
        M: RosMessage + DeserializeOwned + Validate + Send + Sync + 'static,
    {
        let qos = match kind {
            TopicKind::Ros => crate::topics::qos_of(topic, depth),
            TopicKind::Dds => crate::qos::latched(depth),
        };
        self.backend.subscribe(Box::new(TypedSub::new(topic, qos, kind, check, f)))
    }

    /// A sampled subscription (best effort, keep-last `depth`) the core drains itself with
    /// [`Io::drain`] (a display that wakes a few times a second, not for every sample).
    pub fn subscribe_polled<M>(&mut self, topic: &str, depth: usize, f: fn(M) -> In) -> InputId
    where
        M: RosMessage + DeserializeOwned + Validate + Send + Sync + 'static,
    {
        let sub = TypedSub::new(topic, crate::qos::sampled(depth), TopicKind::Ros, Check::Validate, move |m, _| f(m));
        self.backend.subscribe_polled(Box::new(sub))
    }

    /// Ends a subscription (its samples stop arriving).
    pub fn unsubscribe(&mut self, id: InputId) {
        self.backend.unsubscribe(id)
    }

    /// At most `max` samples of a polled subscription received since the last drain.
    pub fn drain(&mut self, id: InputId, max: usize) -> Vec<In> {
        self.backend.drain(id, max)
    }

    pub fn publish<M: 'static>(&mut self, out: Out<M>, m: M) {
        let mut slot = Some(m);
        self.backend.publish(out.id, &mut slot);
    }

    /// A read-only parameter's value learned after start.
    pub fn learn(&mut self, name: &str, value: ParameterValue) {
        self.backend.learn(name, value)
    }

    /// Several read-only parameters' values learned at once, in order.
    pub fn learn_all<'n>(&mut self, values: impl IntoIterator<Item = (&'n str, ParameterValue)>) {
        for (name, value) in values {
            self.learn(name, value);
        }
    }

    /// The plan fields of an assignment as the learned values of [`crate::params::plan_specs`].
    pub fn learn_plan(&mut self, a: &coverage_msgs::coverage_swarm_msgs::RegionAssignment) {
        self.learn_all(crate::params::plan_values(a))
    }

    pub fn subscription_count(&self, topic: &str) -> usize {
        self.backend.subscription_count(topic)
    }

    pub fn publisher_count(&self, topic: &str) -> usize {
        self.backend.publisher_count(topic)
    }

    /// Ends the node after this callback, its run complete.
    pub fn stop(&mut self) {
        self.backend.stop(Ok(()))
    }

    /// Ends the node after this callback with `e`.
    pub fn fail(&mut self, e: NodeError) {
        self.backend.stop(Err(e))
    }

    /// A progress line for the operator's terminal.
    pub fn progress(&mut self, line: String) {
        self.backend.progress(line)
    }

    /// Counts a refused sample of `topic`, warned about at a limited rate, as the driver does
    /// with the refusal a callback returns (for a callback that refuses samples of several
    /// topics, e.g. commands held until their writer was announced).
    pub fn drop(&mut self, topic: &str, refusal: &impl Refused) {
        self.backend.drop(topic, refusal.kind(), &refusal.to_string())
    }

    /// Samples dropped so far (undecodable, invalid or refused), of `kind` or of every kind.
    pub fn dropped(&self, kind: Option<DropKind>) -> u64 {
        self.backend.dropped(kind)
    }
}
