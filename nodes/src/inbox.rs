//! The one path every received sample takes before a node core sees it: decode result →
//! `validate()` → counted drop with a rate-limited warning naming the topic and the reason.
//!
//! Warnings are limited per (topic, reason kind): the first drop of a kind is logged at once,
//! later ones are counted and summarised in one line at most once per [`WARN_PERIOD`], so a
//! flood of bad samples cannot flood the log or stall the node's loop with formatting.

use coverage_msgs::Validate;
use std::collections::BTreeMap;
use std::fmt::Display;
use std::time::{Duration, Instant};

/// Shortest time between two warning lines of one (topic, kind).
pub const WARN_PERIOD: Duration = Duration::from_secs(1);

/// Why a sample was dropped (the kind a warning is limited by).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DropKind {
    /// The bytes do not decode as the topic's type.
    Undecodable,
    /// Decoded, but `validate()` or a node's own check refused it.
    Invalid,
    /// A stamp or step outside what the node accepts now (too old, too far ahead, not a step).
    OutOfWindow,
    /// From a writer that is not the one node allowed to publish it.
    ForeignWriter,
}

impl DropKind {
    fn as_str(self) -> &'static str {
        match self {
            DropKind::Undecodable => "does not decode",
            DropKind::Invalid => "invalid",
            DropKind::OutOfWindow => "outside the accepted steps",
            DropKind::ForeignWriter => "not from its controller",
        }
    }
}

#[derive(Debug)]
struct Limiter {
    last_line: Option<Instant>,
    /// Drops since the last line.
    pending: u64,
    /// All drops of this kind.
    total: u64,
}

/// Per-node counters and the warning limiter.
#[derive(Debug, Default)]
pub struct Inbox {
    limiters: BTreeMap<(String, DropKind), Limiter>,
    dropped: u64,
}

impl Inbox {
    /// Samples dropped so far (all topics and kinds).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Drops of `kind` on `topic` so far.
    pub fn dropped_of(&self, topic: &str, kind: DropKind) -> u64 {
        self.limiters.get(&(topic.to_owned(), kind)).map_or(0, |l| l.total)
    }

    /// Drops of `kind` on every topic so far.
    pub fn dropped_of_kind(&self, kind: DropKind) -> u64 {
        self.limiters.iter().filter(|((_, k), _)| *k == kind).map(|(_, l)| l.total).sum()
    }

    /// The decoded and validated sample, or None (counted, warned about at a limited rate).
    pub fn accept<M: Validate, I, E: std::fmt::Debug>(&mut self, topic: &str, r: Result<(M, I), E>) -> Option<(M, I)> {
        match r {
            Err(e) => {
                self.drop(topic, DropKind::Undecodable, &format!("{e:?}"));
                None
            }
            Ok((m, info)) => match m.validate() {
                Ok(()) => Some((m, info)),
                Err(e) => {
                    self.drop(topic, DropKind::Invalid, &e);
                    None
                }
            },
        }
    }

    /// The decoded sample without `validate()`, for a node core that checks it itself (the
    /// simulator turns a non-finite command into a zero command for its step).
    pub fn decoded<M, I, E: std::fmt::Debug>(&mut self, topic: &str, r: Result<(M, I), E>) -> Option<(M, I)> {
        match r {
            Err(e) => {
                self.drop(topic, DropKind::Undecodable, &format!("{e:?}"));
                None
            }
            Ok(x) => Some(x),
        }
    }

    /// Counts one dropped sample and logs it, rate-limited per (topic, kind).
    pub fn drop(&mut self, topic: &str, kind: DropKind, why: &dyn Display) {
        self.drop_at(topic, kind, why, Instant::now());
    }

    /// [`Inbox::drop`] at a given time (for tests). Returns the line logged, if one was.
    pub fn drop_at(&mut self, topic: &str, kind: DropKind, why: &dyn Display, now: Instant) -> Option<String> {
        self.dropped += 1;
        let l =
            self.limiters.entry((topic.to_owned(), kind)).or_insert(Limiter { last_line: None, pending: 0, total: 0 });
        l.total += 1;
        l.pending += 1;
        let due = l.last_line.is_none_or(|t| now.duration_since(t) >= WARN_PERIOD);
        if !due {
            return None;
        }
        let line = if l.pending == 1 {
            format!("{topic}: dropped a sample ({}): {why}", kind.as_str())
        } else {
            format!(
                "{topic}: dropped {} samples ({}) in the last {:.1} s, {} in all; the latest: {why}",
                l.pending,
                kind.as_str(),
                l.last_line.map_or(0.0, |t| now.duration_since(t).as_secs_f64()),
                l.total
            )
        };
        l.last_line = Some(now);
        l.pending = 0;
        log::warn!("{line}");
        Some(line)
    }
}

/// A warning that repeats (a state, not a sample): logged at most once per [`WARN_PERIOD`],
/// with the number of occurrences since the last line.
#[derive(Debug, Default)]
pub struct RateLimited {
    last_line: Option<crate::time::Moment>,
    pending: u64,
}

impl RateLimited {
    /// Logs `msg` at WARN if due; returns the line logged.
    pub fn warn(&mut self, now: crate::time::Moment, msg: impl FnOnce() -> String) -> Option<String> {
        self.pending += 1;
        if self.last_line.is_some_and(|t| now.saturating_duration_since(t) < WARN_PERIOD) {
            return None;
        }
        let line =
            if self.pending > 1 { format!("{} ({} times since the last report)", msg(), self.pending) } else { msg() };
        self.last_line = Some(now);
        self.pending = 0;
        log::warn!("{line}");
        Some(line)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use coverage_msgs::builtin_interfaces::Time;
    use coverage_msgs::geometry_msgs::PoseStamped;

    #[test]
    fn a_flood_gives_one_line_per_period_with_its_count() {
        let mut inbox = Inbox::default();
        let t0 = Instant::now();
        let mut lines = Vec::new();
        for i in 0..10_000u64 {
            // 10 000 drops over 2 s of (simulated) time.
            let now = t0 + Duration::from_micros(i * 200);
            lines.extend(inbox.drop_at("/robot_1/cmd_vel", DropKind::Invalid, &"bad", now));
        }
        assert_eq!(inbox.dropped(), 10_000);
        assert_eq!(inbox.dropped_of("/robot_1/cmd_vel", DropKind::Invalid), 10_000);
        assert!(lines.len() <= 3, "{} lines: {lines:?}", lines.len());
        assert!(lines[0].contains("dropped a sample"));
        assert!(lines[1].contains("dropped 5000 samples"), "{}", lines[1]);
        // Another topic or kind is limited on its own.
        assert!(inbox.drop_at("/robot_2/cmd_vel", DropKind::Invalid, &"bad", t0 + Duration::from_millis(1)).is_some());
        assert!(inbox
            .drop_at("/robot_1/cmd_vel", DropKind::Undecodable, &"x", t0 + Duration::from_millis(1))
            .is_some());
    }

    #[test]
    fn accept_counts_undecodable_and_invalid_samples() {
        let mut inbox = Inbox::default();
        let ok: Result<(PoseStamped, ()), &str> = Ok((PoseStamped::default(), ()));
        assert!(inbox.accept("/p", ok).is_some());
        let bad = PoseStamped {
            header: coverage_msgs::std_msgs::Header::new(Time::new(0, 2_000_000_000), "world"),
            ..Default::default()
        };
        assert!(inbox.accept("/p", Ok::<_, &str>((bad, ()))).is_none());
        assert!(inbox.accept::<PoseStamped, (), _>("/p", Err("garbage")).is_none());
        assert_eq!(inbox.dropped(), 2);
        assert_eq!(inbox.dropped_of("/p", DropKind::Invalid), 1);
        assert_eq!(inbox.dropped_of("/p", DropKind::Undecodable), 1);
    }

    #[test]
    fn repeated_states_are_reported_at_a_limited_rate() {
        let mut r = RateLimited::default();
        let t0 = crate::time::Moment::ZERO;
        let n = (0..100).filter_map(|i| r.warn(t0 + Duration::from_millis(i * 30), || "late".into())).count();
        assert_eq!(n, 3, "0 s, ~1 s and ~2 s");
    }
}
