//! Typed endpoints behind [`super::io::Io`]'s untyped backend: a publisher or subscription of
//! one message type, created on a [`RosNode`] when the core asks for it.

use super::io::{CallId, Check, InputId, TopicKind};
use crate::error::NodeError;
use crate::inbox::{DropKind, Inbox};
use crate::ros::RosNode;
use coverage_msgs::rmw_dds_common::Gid;
use coverage_msgs::{RosMessage, Validate};
use futures::stream::{BoxStream, StreamExt};
use ros2_client::{Context, MessageInfo, MessageTypeName, Publisher, QosProfile, Subscription};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::any::Any;
use std::fmt::Debug;
use std::marker::PhantomData;
use std::sync::Arc;

/// Why a received sample or request is no input of the core: its kind (warnings are limited by
/// it) and the reason (the warning's text).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{reason}")]
pub struct Dropped {
    pub kind: DropKind,
    pub reason: String,
}

/// A received sample as the driver hands it on: the core's input, or why it was dropped.
pub type Received<In> = Result<In, Dropped>;

/// A publisher to create.
pub trait MakePublisher: Send {
    fn topic(&self) -> &str;
    fn create(&self, node: &mut RosNode) -> Result<Box<dyn ErasedPub>, NodeError>;
    /// The message in `msg` (an `Option<M>` of this publisher's type), boxed: for a backend that
    /// keeps what is published (unit tests).
    fn take_boxed(&self, msg: &mut dyn Any) -> Option<Box<dyn Any + Send>>;
}

/// A publisher of some type, fed an `Option<M>` of its type.
pub trait ErasedPub: Send {
    fn publish(&self, msg: &mut dyn Any);
}

/// A subscription to create: as a stream of inputs, or drained on demand.
pub trait MakeSubscription<In>: Send {
    fn topic(&self) -> &str;
    fn create(
        self: Box<Self>,
        node: &mut RosNode,
        ctx: &Context,
        id: InputId,
    ) -> Result<BoxStream<'static, (InputId, Received<In>)>, NodeError>;
}

/// A sampled subscription the core drains itself.
pub trait PolledSubscription<In>: Send {
    fn topic(&self) -> &str;
    fn create(self: Box<Self>, node: &mut RosNode, ctx: &Context) -> Result<Box<dyn Drain<In>>, NodeError>;
}

/// A created polled subscription.
pub trait Drain<In>: Send {
    /// At most `max` samples received since the last drain; dropped ones counted in `inbox`.
    fn drain(&self, max: usize, topic: &str, inbox: &mut Inbox) -> Vec<In>;
}

pub struct TypedPub<M> {
    topic: String,
    qos: QosProfile,
    _m: PhantomData<fn(M)>,
}

impl<M> TypedPub<M> {
    pub fn new(topic: &str, qos: QosProfile) -> TypedPub<M> {
        TypedPub { topic: topic.to_owned(), qos, _m: PhantomData }
    }
}

struct Pub<M: Serialize> {
    publisher: Publisher<M>,
    topic: String,
}

impl<M: Serialize + Debug + 'static> ErasedPub for Pub<M>
where
    Publisher<M>: Send,
{
    fn publish(&self, msg: &mut dyn Any) {
        if let Some(m) = msg.downcast_mut::<Option<M>>().and_then(Option::take) {
            crate::ros::publish(&self.publisher, m, &self.topic);
        }
    }
}

impl<M> MakePublisher for TypedPub<M>
where
    M: RosMessage + Serialize + Debug + Send + 'static,
    Publisher<M>: Send,
{
    fn topic(&self) -> &str {
        &self.topic
    }
    fn create(&self, node: &mut RosNode) -> Result<Box<dyn ErasedPub>, NodeError> {
        let publisher = node.publisher::<M>(&self.topic, &self.qos)?;
        Ok(Box::new(Pub { publisher, topic: self.topic.clone() }))
    }
    fn take_boxed(&self, msg: &mut dyn Any) -> Option<Box<dyn Any + Send>> {
        msg.downcast_mut::<Option<M>>().and_then(Option::take).map(|m| Box::new(m) as Box<dyn Any + Send>)
    }
}

pub struct TypedSub<M, F> {
    topic: String,
    qos: QosProfile,
    kind: TopicKind,
    check: Check,
    f: F,
    _m: PhantomData<fn(M)>,
}

impl<M, F> TypedSub<M, F> {
    pub fn new(topic: &str, qos: QosProfile, kind: TopicKind, check: Check, f: F) -> TypedSub<M, F> {
        TypedSub { topic: topic.to_owned(), qos, kind, check, f, _m: PhantomData }
    }
}

fn gid_of(info: &MessageInfo) -> Gid {
    Gid::new(info.publisher_gid().to_bytes16())
}

/// A decoded sample through the check, as the core's input.
fn convert<M: Validate, In>(
    r: Result<(M, MessageInfo), ros2_client::ReadError>,
    check: Check,
    f: &impl Fn(M, Gid) -> In,
) -> Received<In> {
    match r {
        Err(e) => Err(Dropped { kind: DropKind::Undecodable, reason: format!("{e:?}") }),
        Ok((m, info)) => {
            if check == Check::Validate {
                m.validate().map_err(|e| Dropped { kind: DropKind::Invalid, reason: e.to_string() })?;
            }
            Ok(f(m, gid_of(&info)))
        }
    }
}

impl<M, F> TypedSub<M, F>
where
    M: RosMessage + DeserializeOwned + 'static,
{
    fn subscription(&self, node: &mut RosNode, ctx: &Context) -> Result<Subscription<M>, NodeError> {
        match self.kind {
            TopicKind::Ros => node.subscription::<M>(&self.topic, &self.qos),
            TopicKind::Dds => {
                let t = ctx
                    .create_topic(self.topic.clone(), MessageTypeName::new(M::PACKAGE, M::NAME), &self.qos)
                    .map_err(NodeError::ros)?;
                node.node.create_subscription(&t, Some(self.qos.clone())).map_err(NodeError::ros)
            }
        }
    }
}

impl<M, F, In> MakeSubscription<In> for TypedSub<M, F>
where
    M: RosMessage + DeserializeOwned + Validate + Send + Sync + 'static,
    F: Fn(M, Gid) -> In + Send + Sync + 'static,
    In: Send + 'static,
    Subscription<M>: Send + Sync,
{
    fn topic(&self) -> &str {
        &self.topic
    }
    fn create(
        self: Box<Self>,
        node: &mut RosNode,
        ctx: &Context,
        id: InputId,
    ) -> Result<BoxStream<'static, (InputId, Received<In>)>, NodeError> {
        let sub = Arc::new(self.subscription(node, ctx)?);
        let (check, f) = (self.check, Arc::new(self.f));
        // An owned stream over the subscription: each item is one `async_take`.
        let s = futures::stream::unfold(sub, |s| async move {
            let r = s.async_take().await;
            Some((r, s))
        })
        .map(move |r| (id, convert(r, check, &*f)));
        Ok(s.boxed())
    }
}

struct Polled<M, F> {
    sub: Subscription<M>,
    check: Check,
    f: F,
}

impl<M, F, In> Drain<In> for Polled<M, F>
where
    M: DeserializeOwned + Validate + 'static,
    F: Fn(M, Gid) -> In + Send,
    Subscription<M>: Send,
{
    fn drain(&self, max: usize, topic: &str, inbox: &mut Inbox) -> Vec<In> {
        let mut out = Vec::new();
        for _ in 0..max {
            let r = match self.sub.take() {
                Ok(None) => break,
                Ok(Some(x)) => Ok(x),
                Err(e) => Err(e),
            };
            match convert(r, self.check, &self.f) {
                Ok(i) => out.push(i),
                Err(d) => inbox.drop(topic, d.kind, &d.reason),
            }
        }
        out
    }
}

impl<M, F, In> PolledSubscription<In> for TypedSub<M, F>
where
    M: RosMessage + DeserializeOwned + Validate + Send + 'static,
    F: Fn(M, Gid) -> In + Send + 'static,
    In: 'static,
    Subscription<M>: Send,
{
    fn topic(&self) -> &str {
        &self.topic
    }
    fn create(self: Box<Self>, node: &mut RosNode, ctx: &Context) -> Result<Box<dyn Drain<In>>, NodeError> {
        let sub = self.subscription(node, ctx)?;
        Ok(Box::new(Polled { sub, check: self.check, f: self.f }))
    }
}

/// A message as ros2-client's services want it ([`ros2_client::Message`]), around a type of
/// `coverage-msgs` (which does not depend on ros2-client).
#[derive(serde::Serialize, serde::Deserialize, Clone, Debug)]
#[serde(transparent)]
pub struct Wire<T>(pub T);

impl<T: Serialize + DeserializeOwned> ros2_client::Message for Wire<T> {}

/// A service client to create: `name` of type `pkg/srv/Type`.
pub trait MakeClient: Send {
    fn service(&self) -> &str;
    fn create(&self, node: &mut RosNode) -> Result<Box<dyn ErasedClient>, NodeError>;
}

/// A client of some service, fed an `Option<Req>` of its request type; replies are not read
/// (a request whose answer matters is one the backend logs).
pub trait ErasedClient: Send {
    /// Sends the request; false if it could not be written.
    fn call(&self, req: &mut dyn Any) -> bool;
}

pub struct TypedClient<Req, Resp> {
    service: String,
    package: &'static str,
    type_name: &'static str,
    _m: PhantomData<fn(Req, Resp)>,
}

impl<Req, Resp> TypedClient<Req, Resp> {
    pub fn new(service: &str, package: &'static str, type_name: &'static str) -> TypedClient<Req, Resp> {
        TypedClient { service: service.to_owned(), package, type_name, _m: PhantomData }
    }
}

struct Client<Req, Resp>
where
    Wire<Req>: ros2_client::Message,
    Wire<Resp>: ros2_client::Message,
{
    client: ros2_client::Client<Wire<Req>, Wire<Resp>>,
    service: String,
}

impl<Req, Resp> ErasedClient for Client<Req, Resp>
where
    Req: Serialize + DeserializeOwned + Clone + Send + 'static,
    Resp: Serialize + DeserializeOwned + Send + 'static,
    ros2_client::Client<Wire<Req>, Wire<Resp>>: Send,
{
    fn call(&self, req: &mut dyn Any) -> bool {
        let Some(r) = req.downcast_mut::<Option<Req>>().and_then(Option::take) else { return false };
        match self.client.send_request(Wire(r)) {
            Ok(_) => true,
            Err(e) => {
                log::warn!("{}: request not sent: {e:?}", self.service);
                false
            }
        }
    }
}

impl<Req, Resp> MakeClient for TypedClient<Req, Resp>
where
    Req: Serialize + DeserializeOwned + Clone + Send + 'static,
    Resp: Serialize + DeserializeOwned + Send + 'static,
    ros2_client::Client<Wire<Req>, Wire<Resp>>: Send,
{
    fn service(&self) -> &str {
        &self.service
    }
    fn create(&self, node: &mut RosNode) -> Result<Box<dyn ErasedClient>, NodeError> {
        let name = ros2_client::Name::parse(&self.service)
            .map_err(|e| NodeError::Usage(format!("service {}: {e:?}", self.service)))?;
        let qos = crate::qos::service();
        let client = node
            .node
            .create_client::<Wire<Req>, Wire<Resp>>(
                ros2_client::ServiceMapping::Enhanced,
                &name,
                &ros2_client::ServiceTypeName::new(self.package, self.type_name),
                qos.clone(),
                qos,
            )
            .map_err(NodeError::ros)?;
        Ok(Box::new(Client { client, service: self.service.clone() }))
    }
}

/// What a served service answers to a request refused before the core saw it (one that fails
/// `validate()`): a response that says so, or None when the type cannot say it (an `Empty`
/// reply would read as success; the client gets no reply).
pub trait ErrorReply: Sized {
    fn refusal(why: &str) -> Option<Self>;
}

impl ErrorReply for coverage_msgs::std_srvs::TriggerResponse {
    fn refusal(why: &str) -> Option<Self> {
        Some(Self::new(false, format!("refused: {why}")))
    }
}

impl ErrorReply for coverage_msgs::std_srvs::SetBoolResponse {
    fn refusal(why: &str) -> Option<Self> {
        Some(Self::new(false, format!("refused: {why}")))
    }
}

impl ErrorReply for coverage_msgs::std_srvs::EmptyResponse {
    fn refusal(_why: &str) -> Option<Self> {
        None
    }
}

/// A request the check refused: why, and the error reply (boxed response) if the type has one.
pub struct RefusedCall {
    pub dropped: Dropped,
    pub reply: Option<Box<dyn Any + Send>>,
}

/// A service server to create: `name` of the service type `S`, each request the core's input.
pub trait MakeServer<In>: Send {
    fn service(&self) -> &str;
    /// The server (answers go through it) and the stream of its requests as inputs `id`; `server`
    /// is the index [`CallId`]s carry.
    #[allow(clippy::type_complexity)]
    fn create(
        self: Box<Self>,
        node: &mut RosNode,
        id: InputId,
        server: usize,
    ) -> Result<(Box<dyn ErasedServer>, BoxStream<'static, (InputId, Received<In>)>), NodeError>;
    /// A request (`req`, an `Option<S::Request>`) through the check, as the driver's stream does
    /// it: the core's input, or the refusal (for a backend without DDS).
    fn input(&self, call: CallId, req: &mut dyn Any) -> Result<In, RefusedCall>;
}

/// A created server, fed a boxed response of its type.
pub trait ErasedServer: Send {
    /// Sends the response to `request`; false if it was not sent (wrong type, write error).
    fn respond(&self, request: ros2_client::RmwRequestId, resp: Box<dyn Any + Send>) -> bool;
}

pub struct TypedServer<S, F> {
    service: String,
    f: F,
    _m: PhantomData<fn(S)>,
}

impl<S, F> TypedServer<S, F> {
    pub fn new(service: &str, f: F) -> TypedServer<S, F> {
        TypedServer { service: service.to_owned(), f, _m: PhantomData }
    }
}

/// A received request through `validate()`: the core's input, or the refusal with its error reply.
fn check_request<Req: Validate, Resp: ErrorReply + Send + 'static, In>(
    call: CallId,
    req: Req,
    f: &impl Fn(CallId, Req) -> In,
) -> Result<In, RefusedCall> {
    match req.validate() {
        Ok(()) => Ok(f(call, req)),
        Err(e) => {
            let reason = e.to_string();
            let reply = Resp::refusal(&reason).map(|r| Box::new(r) as Box<dyn Any + Send>);
            Err(RefusedCall { dropped: Dropped { kind: DropKind::Invalid, reason }, reply })
        }
    }
}

type WireServer<S> = ros2_client::Server<
    Wire<<S as coverage_msgs::RosService>::Request>,
    Wire<<S as coverage_msgs::RosService>::Response>,
>;

struct Server<S: coverage_msgs::RosService> {
    server: Arc<WireServer<S>>,
    service: String,
}

fn send_response<S: coverage_msgs::RosService>(
    server: &WireServer<S>,
    service: &str,
    request: ros2_client::RmwRequestId,
    resp: Box<dyn Any + Send>,
) -> bool
where
    S::Request: 'static,
    S::Response: 'static,
{
    let Ok(r) = resp.downcast::<S::Response>() else {
        log::warn!("{service}: a response of another type than {} was not sent", S::RESPONSE_TYPE_NAME);
        return false;
    };
    match server.send_response(request, Wire(*r)) {
        Ok(()) => true,
        Err(e) => {
            log::warn!("{service}: response not sent: {e:?}");
            false
        }
    }
}

impl<S> ErasedServer for Server<S>
where
    S: coverage_msgs::RosService + 'static,
    S::Request: 'static,
    S::Response: 'static,
    WireServer<S>: Send + Sync,
{
    fn respond(&self, request: ros2_client::RmwRequestId, resp: Box<dyn Any + Send>) -> bool {
        send_response::<S>(&self.server, &self.service, request, resp)
    }
}

impl<S, F, In> MakeServer<In> for TypedServer<S, F>
where
    S: coverage_msgs::RosService + 'static,
    S::Request: Validate + Send + Sync + 'static,
    S::Response: ErrorReply + Send + Sync + 'static,
    F: Fn(CallId, S::Request) -> In + Send + Sync + 'static,
    In: Send + 'static,
    WireServer<S>: Send + Sync,
{
    fn service(&self) -> &str {
        &self.service
    }

    fn create(
        self: Box<Self>,
        node: &mut RosNode,
        id: InputId,
        server: usize,
    ) -> Result<(Box<dyn ErasedServer>, BoxStream<'static, (InputId, Received<In>)>), NodeError> {
        let name = ros2_client::Name::parse(&self.service)
            .map_err(|e| NodeError::Usage(format!("service {}: {e:?}", self.service)))?;
        let qos = crate::qos::service();
        let srv = node
            .node
            .create_server::<Wire<S::Request>, Wire<S::Response>>(
                ros2_client::ServiceMapping::Enhanced,
                &name,
                &ros2_client::ServiceTypeName::new(S::PACKAGE, S::NAME),
                qos.clone(),
                qos,
            )
            .map_err(NodeError::ros)?;
        let srv = Arc::new(srv);
        let (replier, service, f) = (srv.clone(), self.service.clone(), Arc::new(self.f));
        // An owned stream over the server: each item is one request, checked; a refused one is
        // answered here with the type's error reply.
        let s = futures::stream::unfold(srv.clone(), |s| async move {
            let r = s.async_receive_request().await;
            Some((r, s))
        })
        .map(move |r| {
            let received = match r {
                Err(e) => Err(Dropped { kind: DropKind::Undecodable, reason: format!("{e:?}") }),
                Ok((request, Wire(req))) => {
                    match check_request::<_, S::Response, _>(CallId { server, request }, req, &*f) {
                        Ok(input) => Ok(input),
                        Err(RefusedCall { dropped, reply }) => {
                            if let Some(reply) = reply {
                                send_response::<S>(&replier, &service, request, reply);
                            }
                            Err(dropped)
                        }
                    }
                }
            };
            (id, received)
        });
        Ok((Box::new(Server::<S> { server: srv, service: self.service.clone() }), s.boxed()))
    }

    fn input(&self, call: CallId, req: &mut dyn Any) -> Result<In, RefusedCall> {
        let Some(r) = req.downcast_mut::<Option<S::Request>>().and_then(Option::take) else {
            let reason = format!("not a {}", S::REQUEST_TYPE_NAME);
            return Err(RefusedCall { dropped: Dropped { kind: DropKind::Undecodable, reason }, reply: None });
        };
        check_request::<_, S::Response, _>(call, r, &self.f)
    }
}
