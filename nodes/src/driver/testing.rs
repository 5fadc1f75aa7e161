//! A [`Backend`] without DDS, for driving a [`NodeCore`] in unit tests: it records the topics a
//! core subscribes and advertises, keeps every published message, the learned parameters and
//! the stop, serves polled inputs from queues the test fills, and records the services a core
//! serves and every response it sends ([`Harness::call`] makes a request).

use super::endpoint::{
    Dropped, MakeClient, MakePublisher, MakeServer, MakeSubscription, PolledSubscription, RefusedCall,
};
use super::io::{Backend, CallId, InputId, Io};
use super::{NodeCore, Refused};
use crate::error::NodeError;
use crate::inbox::Inbox;
use crate::time::Moment;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::RosService;
use ros2_client::ParameterValue;
use std::any::Any;
use std::collections::{BTreeMap, VecDeque};

/// What a core did through its [`Io`].
pub struct TestBackend<In> {
    /// Advertised topics, by output id.
    pub outputs: Vec<String>,
    makers: Vec<Box<dyn MakePublisher>>,
    /// Subscribed topics, by input id, and whether still subscribed.
    pub inputs: Vec<(String, bool)>,
    /// Everything published, in order: (topic, message).
    pub published: Vec<(String, Box<dyn Any + Send>)>,
    pub learned: BTreeMap<String, ParameterValue>,
    pub stopped: Option<Result<(), NodeError>>,
    pub progress: Vec<String>,
    /// Samples a polled input returns at its next drain.
    pub polled: BTreeMap<InputId, VecDeque<In>>,
    /// Discovered readers and writers per topic (what `subscription_count` / `publisher_count` say).
    pub readers: BTreeMap<String, usize>,
    pub writers: BTreeMap<String, usize>,
    /// Service clients, by id, and the service of every request sent, in order.
    pub clients: Vec<String>,
    pub calls: Vec<String>,
    /// Served services, by server index.
    pub served: Vec<String>,
    servers: Vec<Box<dyn MakeServer<In>>>,
    /// Every response sent, in order: (service, call, boxed response), error replies of
    /// refused requests included.
    pub responses: Vec<(String, CallId, Box<dyn Any + Send>)>,
    next_call: i64,
    /// What the driver's inbox would hold (the harness counts refusals here).
    pub drops: Inbox,
}

impl<In> Default for TestBackend<In> {
    fn default() -> Self {
        TestBackend {
            outputs: Vec::new(),
            makers: Vec::new(),
            inputs: Vec::new(),
            published: Vec::new(),
            learned: BTreeMap::new(),
            stopped: None,
            progress: Vec::new(),
            polled: BTreeMap::new(),
            readers: BTreeMap::new(),
            writers: BTreeMap::new(),
            clients: Vec::new(),
            calls: Vec::new(),
            served: Vec::new(),
            servers: Vec::new(),
            responses: Vec::new(),
            next_call: 0,
            drops: Inbox::default(),
        }
    }
}

impl<In: 'static> TestBackend<In> {
    /// Removes and returns the messages of type `M` published on `topic`, in order.
    pub fn take<M: 'static>(&mut self, topic: &str) -> Vec<M> {
        let mut out = Vec::new();
        let mut keep = Vec::new();
        for (t, m) in self.published.drain(..) {
            if t == topic && m.is::<M>() {
                out.push(*m.downcast::<M>().expect("checked"));
            } else {
                keep.push((t, m));
            }
        }
        self.published = keep;
        out
    }

    /// The topics published on, in order (one entry per message).
    pub fn topics_published(&self) -> Vec<&str> {
        self.published.iter().map(|(t, _)| t.as_str()).collect()
    }

    /// The input id of a subscribed topic.
    pub fn input(&self, topic: &str) -> Option<InputId> {
        self.inputs.iter().position(|(t, on)| t == topic && *on).map(InputId)
    }

    pub fn subscribed(&self, topic: &str) -> bool {
        self.input(topic).is_some()
    }

    pub fn advertised(&self, topic: &str) -> bool {
        self.outputs.iter().any(|t| t == topic)
    }

    pub fn serves(&self, service: &str) -> bool {
        self.served.iter().any(|s| s == service)
    }

    /// The responses of type `R` sent on `service`, in order (removed).
    pub fn take_responses<R: 'static>(&mut self, service: &str) -> Vec<R> {
        let mut out = Vec::new();
        let mut keep = Vec::new();
        for (s, c, r) in self.responses.drain(..) {
            if s == service && r.is::<R>() {
                out.push(*r.downcast::<R>().expect("checked"));
            } else {
                keep.push((s, c, r));
            }
        }
        self.responses = keep;
        out
    }

    /// A request of `service` as the driver would deliver it: the core's input, or (refused by
    /// the check: counted, its error reply recorded) the reason.
    fn request<R: 'static>(&mut self, service: &str, req: R) -> Result<(CallId, In), CallError> {
        let server = self
            .served
            .iter()
            .position(|s| s == service)
            .ok_or_else(|| CallError::NotServed { service: service.to_owned() })?;
        self.next_call += 1;
        let request = ros2_client::RmwRequestId { sequence_number: self.next_call, ..Default::default() };
        let call = CallId { server, request };
        match self.servers[server].input(call, &mut Some(req)) {
            Ok(input) => Ok((call, input)),
            Err(RefusedCall { dropped, reply }) => {
                self.drops.drop(service, dropped.kind, &dropped.reason);
                if let Some(r) = reply {
                    self.responses.push((service.to_owned(), call, r));
                }
                Err(CallError::Refused(dropped))
            }
        }
    }
}

impl<In: 'static> Backend<In> for TestBackend<In> {
    fn advertise(&mut self, make: Box<dyn MakePublisher>) -> usize {
        self.outputs.push(make.topic().to_owned());
        self.makers.push(make);
        self.outputs.len() - 1
    }
    fn subscribe(&mut self, make: Box<dyn MakeSubscription<In>>) -> InputId {
        self.inputs.push((make.topic().to_owned(), true));
        InputId(self.inputs.len() - 1)
    }
    fn subscribe_polled(&mut self, make: Box<dyn PolledSubscription<In>>) -> InputId {
        self.inputs.push((make.topic().to_owned(), true));
        InputId(self.inputs.len() - 1)
    }
    fn unsubscribe(&mut self, id: InputId) {
        if let Some(i) = self.inputs.get_mut(id.0) {
            i.1 = false;
        }
    }
    fn client(&mut self, make: Box<dyn MakeClient>) -> usize {
        self.clients.push(make.service().to_owned());
        self.clients.len() - 1
    }
    fn call(&mut self, client: usize, _req: &mut dyn Any) -> bool {
        let Some(service) = self.clients.get(client).cloned() else { return false };
        self.calls.push(service);
        true
    }
    fn serve(&mut self, make: Box<dyn MakeServer<In>>) -> InputId {
        self.served.push(make.service().to_owned());
        self.servers.push(make);
        self.inputs.push((self.served.last().cloned().unwrap_or_default(), true));
        InputId(self.inputs.len() - 1)
    }
    fn respond(&mut self, call: CallId, resp: Box<dyn Any + Send>) -> bool {
        let Some(service) = self.served.get(call.server).cloned() else { return false };
        self.responses.push((service, call, resp));
        true
    }
    fn publish(&mut self, out: usize, msg: &mut dyn Any) {
        if let Some(m) = self.makers.get(out).and_then(|mk| mk.take_boxed(msg)) {
            self.published.push((self.outputs[out].clone(), m));
        }
    }
    fn drain(&mut self, id: InputId, max: usize) -> Vec<In> {
        let q = self.polled.entry(id).or_default();
        let n = max.min(q.len());
        q.drain(..n).collect()
    }
    fn learn(&mut self, name: &str, value: ParameterValue) {
        self.learned.insert(name.to_owned(), value);
    }
    fn subscription_count(&self, topic: &str) -> usize {
        self.readers.get(topic).copied().unwrap_or(0)
    }
    fn publisher_count(&self, topic: &str) -> usize {
        self.writers.get(topic).copied().unwrap_or(0)
    }
    fn stop(&mut self, result: Result<(), NodeError>) {
        if !matches!(self.stopped, Some(Err(_))) {
            self.stopped = Some(result);
        }
    }
    fn progress(&mut self, line: String) {
        self.progress.push(line);
    }
    fn dropped(&self, kind: Option<crate::inbox::DropKind>) -> u64 {
        kind.map_or(self.drops.dropped(), |k| self.drops.dropped_of_kind(k))
    }
    fn drop(&mut self, topic: &str, kind: crate::inbox::DropKind, why: &str) {
        self.drops.drop(topic, kind, &why);
    }
}

/// A core with a [`TestBackend`]: call its callbacks at chosen moments.
pub struct Harness<C: NodeCore> {
    pub core: C,
    pub io: TestBackend<C::Input>,
}

/// Why [`Harness::call`] delivered no call to the core.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CallError {
    #[error("{service} is not served")]
    NotServed { service: String },
    /// Refused by the check (counted, its error reply recorded) or by the core.
    #[error(transparent)]
    Refused(#[from] Dropped),
}

impl<C: NodeCore> Harness<C> {
    /// Starts `core` at `now`.
    pub fn start(mut core: C, now: Moment) -> Harness<C> {
        let mut io = TestBackend::default();
        core.start(&mut Io::new(now, Time::ZERO, &mut io));
        Harness { core, io }
    }

    /// Delivers one input at `now`; a refusal is counted as the driver counts it.
    pub fn input(&mut self, input: C::Input, now: Moment) -> Result<(), Dropped> {
        let r = self.core.on_input(input, &mut Io::new(now, Time::ZERO, &mut self.io));
        r.map_err(|e| {
            let d = Dropped { kind: e.kind(), reason: e.to_string() };
            self.io.drops.drop("test", d.kind, &d.reason);
            d
        })
    }

    /// Calls the core's service `service` of type `S` at `now`: the response the core sent to
    /// this call within the callback (None: not yet), or why the request was refused (by the
    /// check, whose error reply is then in `io.responses`, or by the core).
    pub fn call<S: RosService>(
        &mut self,
        service: &str,
        req: S::Request,
        now: Moment,
    ) -> Result<Option<S::Response>, CallError>
    where
        S::Request: 'static,
        S::Response: 'static,
    {
        let (call, input) = self.io.request(service, req)?;
        self.input(input, now)?;
        let at = self.io.responses.iter().position(|(_, c, r)| *c == call && r.is::<S::Response>());
        Ok(at.map(|i| *self.io.responses.remove(i).2.downcast::<S::Response>().expect("checked")))
    }

    pub fn param(&mut self, name: &str, value: ParameterValue, now: Moment) {
        self.core.on_param(name, &value, &mut Io::new(now, Time::ZERO, &mut self.io));
    }

    /// Calls `on_wake` at `now` if the core asked to be woken by then; true if it was.
    pub fn wake(&mut self, now: Moment) -> bool {
        if self.core.next_wake().is_some_and(|w| w <= now) {
            self.core.on_wake(&mut Io::new(now, Time::ZERO, &mut self.io));
            true
        } else {
            false
        }
    }

    /// Wakes the core at each moment it asks for, up to `until`, as the driver would with no
    /// input arriving; returns the number of wake-ups.
    pub fn run_until(&mut self, until: Moment) -> usize {
        let mut n = 0;
        while let Some(w) = self.core.next_wake().filter(|&w| w <= until) {
            self.core.on_wake(&mut Io::new(w, Time::ZERO, &mut self.io));
            n += 1;
            if self.io.stopped.is_some() || n > 10_000_000 {
                break;
            }
        }
        n
    }

    pub fn finish(self) -> C::Outcome {
        self.core.finish(&self.io.drops)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inbox::DropKind;
    use crate::refusal::Refusal;
    use coverage_msgs::std_srvs::TriggerResponse;
    use coverage_msgs::{Validate, ValidationError};

    /// A service whose request can fail `validate()` (std_srvs' requests never do).
    struct Probe;

    #[derive(serde::Serialize, serde::Deserialize, Clone, Default)]
    struct ProbeRequest {
        value: f64,
    }

    impl Validate for ProbeRequest {
        fn validate(&self) -> Result<(), ValidationError> {
            if self.value.is_finite() {
                Ok(())
            } else {
                Err(ValidationError::NotFinite { field: "value".into() })
            }
        }
    }

    impl RosService for Probe {
        const PACKAGE: &'static str = "probe";
        const NAME: &'static str = "Probe";
        const TYPE_NAME: &'static str = "probe/srv/Probe";
        const REQUEST_TYPE_NAME: &'static str = "probe/srv/Probe_Request";
        const RESPONSE_TYPE_NAME: &'static str = "probe/srv/Probe_Response";
        type Request = ProbeRequest;
        type Response = TriggerResponse;
    }

    /// Answers every request with its value, the even ones at once and the odd ones at the next
    /// input.
    #[derive(Default)]
    struct Echo {
        later: Option<(CallId, f64)>,
    }

    impl NodeCore for Echo {
        type Input = (CallId, ProbeRequest);
        type Refusal = Refusal;
        type Outcome = ();
        fn start(&mut self, io: &mut Io<'_, Self::Input>) {
            io.serve::<Probe>("/probe", |c, r| (c, r));
        }
        fn on_input(&mut self, (call, r): Self::Input, io: &mut Io<'_, Self::Input>) -> Result<(), Refusal> {
            if let Some((c, v)) = self.later.take() {
                io.respond::<Probe>(c, TriggerResponse::new(true, v.to_string()));
            }
            if (r.value as i64) % 2 == 0 {
                io.respond::<Probe>(call, TriggerResponse::new(true, r.value.to_string()));
            } else {
                self.later = Some((call, r.value));
            }
            Ok(())
        }
        fn finish(self, _inbox: &Inbox) {}
    }

    #[test]
    fn a_served_request_reaches_the_core_and_an_invalid_one_gets_the_error_reply() {
        let mut h = Harness::start(Echo::default(), Moment::ZERO);
        assert!(h.io.serves("/probe"));
        let r = h.call::<Probe>("/probe", ProbeRequest { value: 2.0 }, Moment::ZERO).unwrap();
        assert_eq!(r, Some(TriggerResponse::new(true, "2")));
        // Answered later: no response within its callback, then the next input's.
        assert_eq!(h.call::<Probe>("/probe", ProbeRequest { value: 3.0 }, Moment::ZERO).unwrap(), None);
        assert_eq!(h.call::<Probe>("/probe", ProbeRequest { value: 4.0 }, Moment::ZERO).unwrap().unwrap().message, "4");
        assert_eq!(h.io.take_responses::<TriggerResponse>("/probe"), vec![TriggerResponse::new(true, "3")]);
        // Refused by the check: counted, answered with the error reply, never seen by the core.
        let e = h.call::<Probe>("/probe", ProbeRequest { value: f64::NAN }, Moment::ZERO).unwrap_err();
        assert!(e.to_string().contains("value"), "{e}");
        assert_eq!(h.io.dropped(Some(DropKind::Invalid)), 1);
        let replies = h.io.take_responses::<TriggerResponse>("/probe");
        assert_eq!(replies.len(), 1);
        assert!(!replies[0].success && replies[0].message.starts_with("refused: value"), "{replies:?}");
        assert!(h.core.later.is_none());
        assert!(h.call::<Probe>("/other", ProbeRequest::default(), Moment::ZERO).is_err(), "not served");
    }
}
