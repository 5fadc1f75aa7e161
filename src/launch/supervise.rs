//! The supervision rules of `swarm launch` as a plain state machine: node starts, exits, signals to
//! the launcher and the passing of time go in, [`Action`]s come out. No processes, no clock: the
//! caller passes `now` and carries the actions out (`run.rs`).
//!
//! The rules (ROS 2 launch's `respawn`, `respawn_delay`, `respawn_max_retries` and
//! `on_exit: shutdown`, documented in `docs/launch-spec-format.md`):
//!
//! * A node with `on_exit: shutdown` ends the launch when it exits on its own: the others are
//!   stopped; the launch succeeds if that node exited 0 and fails otherwise.
//! * A node with `respawn` is started again `respawn_delay` after it exits on its own, whatever its
//!   exit status, at most `respawn_max_retries` times (unlimited when not given).
//! * Any other node exiting on its own leaves the set and the launch goes on; a non-zero exit (or a
//!   signal the launcher did not send) is logged and fails the launch when it ends.
//! * Stopping (a signal to the launcher, or an `on_exit: shutdown` node exiting): SIGINT to every
//!   running node, SIGKILL to those still running after the grace period; pending respawns are
//!   cancelled. A second signal sends SIGKILL at once.
//! * The launch ends when no node runs and none waits to be respawned.

use std::time::{Duration, Instant};

/// What happens when a node exits on its own (beside `respawn`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OnExit {
    /// The node leaves the set; the launch goes on (ROS 2's default).
    #[default]
    Continue,
    /// `on_exit: shutdown`: the launch ends.
    Shutdown,
}

/// A node's supervision policy, from its spec entry.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Policy {
    /// `respawn`: start the node again when it exits on its own.
    pub respawn: bool,
    /// `respawn_delay`: the wait between the exit and the new start.
    pub respawn_delay: Duration,
    /// `respawn_max_retries`: the most restarts (`None`: no limit).
    pub respawn_max_retries: Option<u32>,
    pub on_exit: OnExit,
}

impl Policy {
    /// `respawn, delay 1 s, at most 5` for messages.
    fn describe_limit(&self, restarts: u32) -> String {
        match self.respawn_max_retries {
            Some(m) => format!("respawn {restarts} of {m}"),
            None => format!("respawn {restarts}, no limit"),
        }
    }
}

/// How a process ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exit {
    Code(i32),
    Signal(i32),
}

impl Exit {
    pub fn success(self) -> bool {
        self == Exit::Code(0)
    }

    /// `exit code 3`, `signal 9 (SIGKILL)`.
    pub fn describe(self) -> String {
        match self {
            Exit::Code(c) => format!("exit code {c}"),
            Exit::Signal(s) => format!("signal {s} ({})", signal_name(s)),
        }
    }
}

pub fn signal_name(s: i32) -> &'static str {
    match s {
        libc::SIGHUP => "SIGHUP",
        libc::SIGINT => "SIGINT",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGILL => "SIGILL",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGKILL => "SIGKILL",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGTERM => "SIGTERM",
        _ => "signal",
    }
}

/// What the caller must do.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Action {
    /// Start node `i` (again); report the result with [`Supervisor::started`] or
    /// [`Supervisor::spawn_failed`].
    Spawn(usize),
    /// Send `sig` to node `i`'s process group.
    Signal(usize, i32),
    /// Print a launcher message (the caller adds the `[launch] ` prefix).
    Say(String),
}

/// A signal to the launcher itself.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LauncherSignal {
    Int,
    Term,
}

impl LauncherSignal {
    fn name(self) -> &'static str {
        match self {
            LauncherSignal::Int => "SIGINT",
            LauncherSignal::Term => "SIGTERM",
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
enum State {
    /// Not started yet (before the first [`Action::Spawn`] is carried out).
    Pending,
    /// Running as `pid`; `sent`: the signals the launcher sent to it.
    Running { pid: u32, sent: Vec<i32> },
    /// Exited; to be started again at `at`.
    Respawning { at: Instant },
    /// Exited for good.
    Gone,
}

struct Node {
    label: String,
    policy: Policy,
    state: State,
    /// Times the node was started again.
    restarts: u32,
}

#[derive(Clone, Debug, PartialEq)]
enum Why {
    Signal(LauncherSignal),
    /// An `on_exit: shutdown` node exited (its label, whether with 0).
    Shutdown(String, bool),
    /// The launcher could not start a node.
    Failed,
}

/// Why a node makes the launch fail; `node` is its label.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Failure {
    /// `error` is what the launcher's start of `cmd` reported.
    #[error("node '{node}' could not be started ({cmd}): {error}")]
    NotStarted { node: String, cmd: String, error: String },
    #[error("node '{node}': waiting for it failed: {error}")]
    WaitFailed { node: String, error: String },
    /// Exited other than with 0 (on its own), or other than as asked (`after_sigint`).
    #[error("node '{node}' exited with {}{}", exit.describe(), if *after_sigint { " after SIGINT" } else { "" })]
    Exited { node: String, exit: Exit, after_sigint: bool },
}

/// The launch failed: its first failure, and how many more there were.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{first}{}", if *more > 0 { format!(" (and {more} more failure(s) above)") } else { String::new() })]
pub struct LaunchFailed {
    pub first: Failure,
    pub more: usize,
}

/// The launch's supervision state.
pub struct Supervisor {
    nodes: Vec<Node>,
    grace: Duration,
    stopping: Option<Why>,
    /// When the stragglers get SIGKILL (while stopping, until they did).
    kill_at: Option<Instant>,
    killed: bool,
    /// Failures in order; the first is the reason the launch failed.
    failures: Vec<Failure>,
    actions: Vec<Action>,
}

impl Supervisor {
    /// The nodes (label, policy) in start order, and the grace period between SIGINT and SIGKILL.
    pub fn new(nodes: impl IntoIterator<Item = (String, Policy)>, grace: Duration) -> Supervisor {
        Supervisor {
            nodes: nodes
                .into_iter()
                .map(|(label, policy)| Node { label, policy, state: State::Pending, restarts: 0 })
                .collect(),
            grace,
            stopping: None,
            kill_at: None,
            killed: false,
            failures: Vec::new(),
            actions: Vec::new(),
        }
    }

    /// The initial starts, in order.
    pub fn start(&mut self) -> Vec<Action> {
        let spawns: Vec<Action> = (0..self.nodes.len()).map(Action::Spawn).collect();
        self.actions.extend(spawns);
        self.take()
    }

    fn take(&mut self) -> Vec<Action> {
        std::mem::take(&mut self.actions)
    }

    fn say(&mut self, s: String) {
        self.actions.push(Action::Say(s));
    }

    fn running(&self) -> impl Iterator<Item = (usize, &Node)> {
        self.nodes.iter().enumerate().filter(|(_, n)| matches!(n.state, State::Running { .. }))
    }

    /// The pid node `i` runs as, if it runs.
    pub fn pid(&self, i: usize) -> Option<u32> {
        match self.nodes.get(i)?.state {
            State::Running { pid, .. } => Some(pid),
            _ => None,
        }
    }

    /// Node `i` was started as `pid` with the command line `cmd` (for the log).
    pub fn started(&mut self, i: usize, pid: u32, cmd: &str) -> Vec<Action> {
        let n = &mut self.nodes[i];
        n.state = State::Running { pid, sent: Vec::new() };
        let m = if n.restarts == 0 {
            format!("started [{}] pid {pid}: {cmd}", n.label)
        } else {
            format!("respawned [{}] pid {pid} ({}): {cmd}", n.label, n.policy.describe_limit(n.restarts))
        };
        self.say(m);
        if self.stopping.is_some() {
            // A start carried out after the stop began (the caller's actions were in flight).
            self.send(i, libc::SIGINT);
        }
        self.take()
    }

    /// Node `i` could not be started: the launch fails.
    pub fn spawn_failed(&mut self, i: usize, cmd: &str, err: &str, now: Instant) -> Vec<Action> {
        self.nodes[i].state = State::Gone;
        let f = Failure::NotStarted { node: self.nodes[i].label.clone(), cmd: cmd.to_string(), error: err.to_string() };
        self.say(f.to_string());
        self.failures.push(f);
        self.stop(Why::Failed, now);
        self.take()
    }

    fn send(&mut self, i: usize, sig: i32) {
        if let State::Running { sent, .. } = &mut self.nodes[i].state {
            sent.push(sig);
            self.actions.push(Action::Signal(i, sig));
        }
    }

    fn stop(&mut self, why: Why, now: Instant) {
        if self.stopping.is_some() {
            return;
        }
        // Pending respawns and starts are cancelled.
        for n in &mut self.nodes {
            if matches!(n.state, State::Respawning { .. } | State::Pending) {
                n.state = State::Gone;
            }
        }
        let names: Vec<String> = self.running().map(|(_, n)| n.label.clone()).collect();
        if !names.is_empty() {
            let because = match &why {
                Why::Signal(s) => format!("{} received", s.name()),
                Why::Shutdown(n, _) => format!("'{n}' exited (on_exit: shutdown)"),
                Why::Failed => "a node failed".to_string(),
            };
            self.say(format!(
                "{because}: stopping {} (SIGINT, then SIGKILL after {} ms)",
                names.join(", "),
                self.grace.as_millis()
            ));
        }
        let ids: Vec<usize> = self.running().map(|(i, _)| i).collect();
        for i in ids {
            self.send(i, libc::SIGINT);
        }
        self.stopping = Some(why);
        self.kill_at = Some(now + self.grace);
    }

    fn kill_rest(&mut self, why: &str) {
        self.killed = true;
        let names: Vec<String> = self.running().map(|(_, n)| n.label.clone()).collect();
        if names.is_empty() {
            return;
        }
        self.say(format!("{why}: sending SIGKILL to {}", names.join(", ")));
        let ids: Vec<usize> = self.running().map(|(i, _)| i).collect();
        for i in ids {
            self.send(i, libc::SIGKILL);
        }
    }

    /// A signal to the launcher.
    pub fn signal(&mut self, s: LauncherSignal, now: Instant) -> Vec<Action> {
        if self.stopping.is_some() {
            self.kill_rest(&format!("second signal ({})", s.name()));
        } else {
            self.stop(Why::Signal(s), now);
        }
        self.take()
    }

    /// Waiting for node `i` failed (the process is lost to the launcher): the launch fails.
    pub fn wait_failed(&mut self, i: usize, err: &str, now: Instant) -> Vec<Action> {
        self.nodes[i].state = State::Gone;
        self.failures.push(Failure::WaitFailed { node: self.nodes[i].label.clone(), error: err.to_string() });
        self.stop(Why::Failed, now);
        self.take()
    }

    /// Node `i` exited with `exit`.
    pub fn exited(&mut self, i: usize, exit: Exit, now: Instant) -> Vec<Action> {
        let State::Running { sent, .. } = std::mem::replace(&mut self.nodes[i].state, State::Gone) else {
            return self.take();
        };
        let label = self.nodes[i].label.clone();
        let desc = exit.describe();
        if !sent.is_empty() {
            // Stopped by the launcher.
            let ok = exit.success() || exit == Exit::Code(130) || matches!(exit, Exit::Signal(s) if sent.contains(&s));
            if ok {
                self.say(format!("node '{label}' stopped ({desc})"));
            } else {
                let f = Failure::Exited { node: label, exit, after_sigint: true };
                self.say(f.to_string());
                self.failures.push(f);
            }
            return self.take();
        }
        let how = if exit.success() { format!("finished ({desc})") } else { format!("exited with {desc}") };
        let policy = self.nodes[i].policy.clone();
        if self.stopping.is_some() {
            // Exited on its own while the others are being stopped: no respawn.
            self.say(format!("node '{label}' {how}"));
            if !exit.success() {
                self.failures.push(Failure::Exited { node: label, exit, after_sigint: false });
            }
        } else if policy.on_exit == OnExit::Shutdown {
            self.say(format!("node '{label}' {how}; it is on_exit: shutdown, so the launch ends"));
            if !exit.success() {
                self.failures.push(Failure::Exited { node: label.clone(), exit, after_sigint: false });
            }
            self.stop(Why::Shutdown(label, exit.success()), now);
        } else if policy.respawn && policy.respawn_max_retries.is_none_or(|m| self.nodes[i].restarts < m) {
            let n = &mut self.nodes[i];
            n.restarts += 1;
            n.state = State::Respawning { at: now + policy.respawn_delay };
            let m = format!(
                "node '{label}' {how}; respawning in {} s ({})",
                policy.respawn_delay.as_secs_f64(),
                policy.describe_limit(n.restarts)
            );
            self.say(m);
        } else {
            let limit = if policy.respawn {
                format!("; respawn_max_retries ({}) reached", self.nodes[i].restarts)
            } else {
                String::new()
            };
            if exit.success() {
                self.say(format!("node '{label}' {how}{limit}"));
            } else {
                self.say(format!("node '{label}' {how}{limit}; the launch goes on and will fail"));
                self.failures.push(Failure::Exited { node: label, exit, after_sigint: false });
            }
        }
        self.take()
    }

    /// The next instant [`Supervisor::tick`] has work: a respawn or the SIGKILL after the grace period.
    pub fn next_deadline(&self) -> Option<Instant> {
        let respawn = self
            .nodes
            .iter()
            .filter_map(|n| match n.state {
                State::Respawning { at } => Some(at),
                _ => None,
            })
            .min();
        let kill = self.kill_at.filter(|_| !self.killed);
        match (respawn, kill) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Time passed: due respawns, the grace period's end.
    pub fn tick(&mut self, now: Instant) -> Vec<Action> {
        if self.kill_at.is_some_and(|t| t <= now) && !self.killed {
            let ms = self.grace.as_millis();
            self.kill_rest(&format!("still running {ms} ms after SIGINT"));
        }
        for i in 0..self.nodes.len() {
            if matches!(self.nodes[i].state, State::Respawning { at } if at <= now) {
                self.nodes[i].state = State::Pending;
                self.actions.push(Action::Spawn(i));
            }
        }
        self.take()
    }

    /// True once no node runs, none waits to be respawned and none is still to be started.
    pub fn finished(&self) -> bool {
        self.nodes.iter().all(|n| n.state == State::Gone)
    }

    /// The launch's result once [`Supervisor::finished`]: the first failure, and how many more.
    pub fn outcome(&self) -> Result<(), LaunchFailed> {
        match self.failures.first() {
            None => Ok(()),
            Some(f) => Err(LaunchFailed { first: f.clone(), more: self.failures.len() - 1 }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GRACE: Duration = Duration::from_millis(500);

    fn policy(respawn: bool, delay_ms: u64, max: Option<u32>, on_exit: OnExit) -> Policy {
        Policy { respawn, respawn_delay: Duration::from_millis(delay_ms), respawn_max_retries: max, on_exit }
    }

    /// A supervisor with every node started (pids 100, 101, …).
    fn running(policies: &[Policy], t: Instant) -> Supervisor {
        let mut s = Supervisor::new(policies.iter().enumerate().map(|(i, p)| (format!("n{i}"), p.clone())), GRACE);
        let spawns = s.start();
        assert_eq!(spawns, (0..policies.len()).map(Action::Spawn).collect::<Vec<_>>());
        for i in 0..policies.len() {
            s.started(i, 100 + i as u32, "cmd");
        }
        let _ = t;
        s
    }

    fn says(actions: &[Action], text: &str) -> bool {
        actions.iter().any(|a| matches!(a, Action::Say(s) if s.contains(text)))
    }

    fn signals(actions: &[Action]) -> Vec<(usize, i32)> {
        actions.iter().filter_map(|a| if let Action::Signal(i, s) = a { Some((*i, *s)) } else { None }).collect()
    }

    #[test]
    fn a_plain_node_failing_leaves_the_set_and_the_launch_fails_at_its_end() {
        let t = Instant::now();
        let mut s = running(&[Policy::default(), Policy::default()], t);
        let a = s.exited(1, Exit::Code(3), t);
        assert!(says(&a, "node 'n1' exited with exit code 3; the launch goes on and will fail"), "{a:?}");
        assert!(signals(&a).is_empty(), "nobody is stopped: {a:?}");
        assert!(!s.finished());
        let a = s.signal(LauncherSignal::Int, t);
        assert_eq!(signals(&a), [(0, libc::SIGINT)]);
        s.exited(0, Exit::Signal(libc::SIGINT), t);
        assert!(s.finished());
        assert_eq!(s.outcome().map_err(|e| e.to_string()), Err("node 'n1' exited with exit code 3".to_string()));
    }

    #[test]
    fn on_exit_shutdown_ends_the_launch_with_the_nodes_status() {
        for (exit, ok) in [(Exit::Code(0), true), (Exit::Code(1), false), (Exit::Signal(libc::SIGSEGV), false)] {
            let t = Instant::now();
            let mut s = running(&[Policy::default(), policy(false, 0, None, OnExit::Shutdown)], t);
            let a = s.exited(1, exit, t);
            assert!(says(&a, "it is on_exit: shutdown, so the launch ends"), "{a:?}");
            assert!(says(&a, "'n1' exited (on_exit: shutdown): stopping n0"), "{a:?}");
            assert_eq!(signals(&a), [(0, libc::SIGINT)]);
            s.exited(0, Exit::Code(130), t);
            assert!(s.finished());
            assert_eq!(s.outcome().is_ok(), ok, "{exit:?}: {:?}", s.outcome());
        }
    }

    #[test]
    fn respawn_waits_its_delay_whatever_the_exit_status_and_counts_restarts() {
        let t = Instant::now();
        let mut s = running(&[policy(true, 1000, None, OnExit::Continue), Policy::default()], t);
        for (k, exit) in [Exit::Signal(libc::SIGKILL), Exit::Code(0), Exit::Code(2)].into_iter().enumerate() {
            let now = t + Duration::from_secs(10 * k as u64);
            let a = s.exited(0, exit, now);
            assert!(says(&a, &format!("respawning in 1 s (respawn {}, no limit)", k + 1)), "{a:?}");
            assert!(!s.finished());
            assert_eq!(s.next_deadline(), Some(now + Duration::from_secs(1)));
            assert!(s.tick(now + Duration::from_millis(999)).is_empty(), "not before its delay");
            assert_eq!(s.tick(now + Duration::from_secs(1)), [Action::Spawn(0)]);
            assert_eq!(s.next_deadline(), None);
            let a = s.started(0, 200 + k as u32, "cmd");
            assert!(says(&a, &format!("respawned [n0] pid {} (respawn {}, no limit): cmd", 200 + k, k + 1)), "{a:?}");
            assert_eq!(s.pid(0), Some(200 + k as u32));
        }
        assert_eq!(s.outcome(), Ok(()), "respawned exits are no failures");
    }

    #[test]
    fn respawn_stops_at_its_limit_and_then_the_exit_counts_like_a_plain_one() {
        let t = Instant::now();
        let mut s = running(&[policy(true, 0, Some(2), OnExit::Continue), Policy::default()], t);
        for k in 1..=2 {
            let a = s.exited(0, Exit::Code(1), t);
            assert!(says(&a, &format!("(respawn {k} of 2)")), "{a:?}");
            assert_eq!(s.tick(t), [Action::Spawn(0)]);
            s.started(0, 300 + k, "cmd");
        }
        let a = s.exited(0, Exit::Code(1), t);
        assert!(says(&a, "respawn_max_retries (2) reached; the launch goes on and will fail"), "{a:?}");
        assert!(s.tick(t + Duration::from_secs(60)).is_empty());
        s.signal(LauncherSignal::Term, t);
        s.exited(1, Exit::Signal(libc::SIGINT), t);
        assert!(s.finished());
        assert!(s.outcome().is_err());
    }

    #[test]
    fn stopping_cancels_pending_respawns_and_kills_stragglers_after_the_grace_period() {
        let t = Instant::now();
        let mut s = running(&[policy(true, 5000, None, OnExit::Continue), Policy::default()], t);
        s.exited(0, Exit::Signal(libc::SIGKILL), t);
        let a = s.signal(LauncherSignal::Int, t);
        assert!(says(&a, "SIGINT received: stopping n1 (SIGINT, then SIGKILL after 500 ms)"), "{a:?}");
        assert_eq!(signals(&a), [(1, libc::SIGINT)], "the respawning node has no process");
        assert_eq!(s.next_deadline(), Some(t + GRACE), "the respawn is cancelled");
        assert_eq!(signals(&s.tick(t + GRACE)), [(1, libc::SIGKILL)]);
        assert_eq!(s.next_deadline(), None);
        let a = s.exited(1, Exit::Signal(libc::SIGKILL), t + GRACE);
        assert!(says(&a, "node 'n1' stopped (signal 9 (SIGKILL))"), "{a:?}");
        assert!(s.finished());
        assert_eq!(s.outcome(), Ok(()));
    }

    #[test]
    fn a_second_signal_kills_at_once_and_a_bad_exit_after_sigint_fails() {
        let t = Instant::now();
        let mut s = running(&[Policy::default(), Policy::default()], t);
        s.signal(LauncherSignal::Int, t);
        let a = s.signal(LauncherSignal::Term, t);
        assert!(says(&a, "second signal (SIGTERM): sending SIGKILL to n0, n1"), "{a:?}");
        assert_eq!(signals(&a), [(0, libc::SIGKILL), (1, libc::SIGKILL)]);
        s.exited(0, Exit::Signal(libc::SIGKILL), t);
        let a = s.exited(1, Exit::Code(4), t);
        assert!(says(&a, "node 'n1' exited with exit code 4 after SIGINT"), "{a:?}");
        assert!(s.finished());
        assert_eq!(
            s.outcome().map_err(|e| e.to_string()),
            Err("node 'n1' exited with exit code 4 after SIGINT".to_string())
        );
    }

    #[test]
    fn a_node_that_cannot_be_started_fails_the_launch_and_stops_the_rest() {
        let t = Instant::now();
        let mut s =
            Supervisor::new([("a".to_string(), Policy::default()), ("b".to_string(), Policy::default())], GRACE);
        s.start();
        s.started(0, 10, "a");
        let a = s.spawn_failed(1, "b", "No such file", t);
        assert!(says(&a, "node 'b' could not be started (b): No such file"), "{a:?}");
        assert_eq!(signals(&a), [(0, libc::SIGINT)]);
        s.exited(0, Exit::Code(0), t);
        assert!(s.finished());
        assert!(s.outcome().unwrap_err().to_string().starts_with("node 'b' could not be started"));
    }

    #[test]
    fn a_start_carried_out_after_the_stop_began_is_stopped_at_once() {
        let t = Instant::now();
        let mut s = running(&[policy(true, 0, None, OnExit::Continue)], t);
        s.exited(0, Exit::Code(1), t);
        assert_eq!(s.tick(t), [Action::Spawn(0)]);
        s.signal(LauncherSignal::Int, t);
        let a = s.started(0, 7, "cmd");
        assert_eq!(signals(&a), [(0, libc::SIGINT)]);
        s.exited(0, Exit::Signal(libc::SIGINT), t);
        assert!(s.finished());
        assert_eq!(s.outcome(), Ok(()));
    }

    #[test]
    fn nodes_finishing_with_zero_end_the_launch_when_the_last_one_does() {
        let t = Instant::now();
        let mut s = running(&[Policy::default(), Policy::default()], t);
        assert!(says(&s.exited(0, Exit::Code(0), t), "node 'n0' finished (exit code 0)"));
        assert!(!s.finished());
        s.exited(1, Exit::Code(0), t);
        assert!(s.finished());
        assert_eq!(s.outcome(), Ok(()));
    }
}
