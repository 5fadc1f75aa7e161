//! Time as the node cores see it: a [`Moment`] on the node's clock, passed in by the driver
//! (wall time since the node started, or the sim time of `/clock` with `use_sim_time`), never
//! read by a core. [`Every`] is a periodic deadline on that clock.

use std::ops::Add;
use std::time::Duration;

/// A point on a node's clock: the time since the clock's origin (wall: the node's start; sim:
/// sim time zero). Monotonic on the wall clock; on `/clock` it follows the clock's source.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Moment(Duration);

impl Moment {
    pub const ZERO: Moment = Moment(Duration::ZERO);

    /// The moment `d` after the origin.
    pub const fn from_origin(d: Duration) -> Moment {
        Moment(d)
    }

    /// The time since the origin.
    pub fn since_origin(self) -> Duration {
        self.0
    }

    /// `self − earlier`, or zero if `earlier` is later.
    pub fn saturating_duration_since(self, earlier: Moment) -> Duration {
        self.0.saturating_sub(earlier.0)
    }

    /// `self + d`, or None past `Duration::MAX`.
    pub fn checked_add(self, d: Duration) -> Option<Moment> {
        self.0.checked_add(d).map(Moment)
    }

    /// `self + d`, saturating (a deadline that never comes).
    pub fn saturating_add(self, d: Duration) -> Moment {
        Moment(self.0.saturating_add(d))
    }
}

impl Add<Duration> for Moment {
    type Output = Moment;
    /// Saturating: a moment past the representable range is a deadline that never comes.
    fn add(self, d: Duration) -> Moment {
        self.saturating_add(d)
    }
}

/// A periodic deadline: due at `next`, then every `period` after the last time it fired
/// (a late wake-up is not bursted to catch up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Every {
    pub period: Duration,
    next: Moment,
}

impl Every {
    /// First due one period after `now`.
    pub fn starting(now: Moment, period: Duration) -> Every {
        Every { period, next: now + period }
    }

    /// First due at once.
    pub fn now(now: Moment, period: Duration) -> Every {
        Every { period, next: now }
    }

    pub fn next(&self) -> Moment {
        self.next
    }

    /// True (and re-armed one period after `now`) if due at `now`.
    pub fn fire(&mut self, now: Moment) -> bool {
        if now < self.next {
            return false;
        }
        self.next = now + self.period;
        true
    }

    /// A new period, due one period after `now`.
    pub fn reset(&mut self, now: Moment, period: Duration) {
        *self = Every::starting(now, period);
    }
}

/// The earliest of some optional moments.
pub fn earliest(ms: impl IntoIterator<Item = Option<Moment>>) -> Option<Moment> {
    ms.into_iter().flatten().min()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(ms: u64) -> Moment {
        Moment::from_origin(Duration::from_millis(ms))
    }

    #[test]
    fn every_fires_once_per_period_and_does_not_burst_after_a_late_wake() {
        let mut e = Every::starting(at(0), Duration::from_millis(100));
        assert!(!e.fire(at(99)));
        assert!(e.fire(at(100)));
        assert!(!e.fire(at(150)));
        // 350 ms late: fires once, next one period after the wake-up.
        assert!(e.fire(at(550)));
        assert_eq!(e.next(), at(650));
        assert!(!e.fire(at(649)));
    }

    #[test]
    fn moments_saturate_instead_of_overflowing() {
        assert_eq!(at(5).saturating_duration_since(at(9)), Duration::ZERO);
        assert_eq!(at(9).saturating_duration_since(at(5)), Duration::from_millis(4));
        assert_eq!(at(1) + Duration::MAX, Moment::from_origin(Duration::MAX));
        assert_eq!(earliest([None, Some(at(3)), Some(at(2))]), Some(at(2)));
        assert_eq!(earliest([None, None]), None);
    }
}
