//! A [`Backend`] without DDS, for driving a [`NodeCore`] in unit tests: it records the topics a
//! core subscribes and advertises, keeps every published message, the learned parameters and
//! the stop, and serves polled inputs from queues the test fills.

use super::endpoint::{MakeClient, MakePublisher, MakeSubscription, PolledSubscription};
use super::io::{Backend, InputId, Io};
use super::{NodeCore, Refused};
use crate::error::NodeError;
use crate::inbox::Inbox;
use crate::time::Moment;
use coverage_msgs::builtin_interfaces::Time;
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

impl<C: NodeCore> Harness<C> {
    /// Starts `core` at `now`.
    pub fn start(mut core: C, now: Moment) -> Harness<C> {
        let mut io = TestBackend::default();
        core.start(&mut Io::new(now, Time::ZERO, &mut io));
        Harness { core, io }
    }

    /// Delivers one input at `now`; a refusal is counted as the driver counts it.
    pub fn input(&mut self, input: C::Input, now: Moment) -> Result<(), String> {
        let r = self.core.on_input(input, &mut Io::new(now, Time::ZERO, &mut self.io));
        r.map_err(|e| {
            let why = e.to_string();
            self.io.drops.drop("test", e.kind(), &why);
            why
        })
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
