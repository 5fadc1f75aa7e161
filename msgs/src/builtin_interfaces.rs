//! `builtin_interfaces`: Time and Duration.

use serde::{Deserialize, Serialize};

use crate::validate::{Validate, ValidationError};

const NANOS_PER_SEC: i64 = 1_000_000_000;

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch (or since sim start).
/// 8 bytes on the wire.
///
/// The time is `sec + nanosec * 1e-9`; `nanosec` should be below 1e9 (negative times have a negative
/// `sec` and a positive `nanosec`, e.g. -0.25 s is `{sec: -1, nanosec: 750_000_000}`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

/// `builtin_interfaces/msg/Duration`: same layout and normalisation as [`Time`]. 8 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

crate::ros_message!(Time, "builtin_interfaces", "Time");
crate::ros_message!(Duration, "builtin_interfaces", "Duration");

/// Splits nanoseconds into (sec, nanosec), saturating at the `i32` seconds range.
fn split_nanos(nanos: i64) -> (i32, u32) {
    let sec = nanos.div_euclid(NANOS_PER_SEC);
    let nsec = nanos.rem_euclid(NANOS_PER_SEC) as u32;
    if sec > i32::MAX as i64 {
        (i32::MAX, 999_999_999)
    } else if sec < i32::MIN as i64 {
        (i32::MIN, 0)
    } else {
        (sec as i32, nsec)
    }
}

/// Rounds seconds to whole nanoseconds; NaN maps to 0, out-of-range values saturate.
fn secs_to_nanos(secs: f64) -> i64 {
    if secs.is_nan() {
        return 0;
    }
    // `as` saturates for out-of-range floats.
    (secs * 1e9).round() as i64
}

macro_rules! time_like {
    ($ty:ident) => {
        impl $ty {
            /// Zero.
            pub const ZERO: $ty = $ty { sec: 0, nanosec: 0 };

            pub const fn new(sec: i32, nanosec: u32) -> Self {
                $ty { sec, nanosec }
            }

            /// From nanoseconds (negative allowed); saturates outside the `i32` seconds range.
            pub fn from_nanos(nanos: i64) -> Self {
                let (sec, nanosec) = split_nanos(nanos);
                $ty { sec, nanosec }
            }

            /// Total nanoseconds. Exact for every value (also unnormalised `nanosec >= 1e9`).
            pub fn to_nanos(&self) -> i64 {
                self.sec as i64 * NANOS_PER_SEC + self.nanosec as i64
            }

            /// From seconds, rounded to the nearest nanosecond; NaN gives zero, saturates out of range.
            pub fn from_secs_f64(secs: f64) -> Self {
                Self::from_nanos(secs_to_nanos(secs))
            }

            /// Seconds as `f64` (nanosecond-exact for |t| below about 104 days).
            pub fn to_secs_f64(&self) -> f64 {
                self.sec as f64 + self.nanosec as f64 * 1e-9
            }

            /// `nanosec < 1e9`.
            pub fn is_normalized(&self) -> bool {
                (self.nanosec as i64) < NANOS_PER_SEC
            }
        }

        impl Validate for $ty {
            fn validate(&self) -> Result<(), ValidationError> {
                if self.is_normalized() {
                    Ok(())
                } else {
                    Err(ValidationError::OutOfRange {
                        field: "nanosec".to_owned(),
                        detail: format!("{} is not below 1e9", self.nanosec),
                    })
                }
            }
        }
    };
}

time_like!(Time);
time_like!(Duration);

impl From<std::time::Duration> for Duration {
    /// Saturates above `i32::MAX` seconds.
    fn from(d: std::time::Duration) -> Self {
        if d.as_secs() > i32::MAX as u64 {
            Duration { sec: i32::MAX, nanosec: 999_999_999 }
        } else {
            Duration { sec: d.as_secs() as i32, nanosec: d.subsec_nanos() }
        }
    }
}

impl std::ops::Add<Duration> for Time {
    type Output = Time;
    fn add(self, d: Duration) -> Time {
        Time::from_nanos(self.to_nanos().saturating_add(d.to_nanos()))
    }
}

impl std::ops::Sub<Time> for Time {
    type Output = Duration;
    fn sub(self, other: Time) -> Duration {
        Duration::from_nanos(self.to_nanos() - other.to_nanos())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nanos_round_trip_and_negative_normalisation() {
        assert_eq!(Time::from_nanos(-250_000_000), Time { sec: -1, nanosec: 750_000_000 });
        assert_eq!(Time::from_nanos(1_500_000_001), Time { sec: 1, nanosec: 500_000_001 });
        for n in [0, 1, -1, 999_999_999, -1_000_000_000, 1_700_000_000_123_456_789] {
            assert_eq!(Time::from_nanos(n).to_nanos(), n);
            assert!(Time::from_nanos(n).is_normalized());
        }
    }

    #[test]
    fn saturates_outside_i32_seconds() {
        assert_eq!(Time::from_nanos(i64::MAX), Time { sec: i32::MAX, nanosec: 999_999_999 });
        assert_eq!(Time::from_nanos(i64::MIN), Time { sec: i32::MIN, nanosec: 0 });
        assert_eq!(Duration::from_secs_f64(f64::INFINITY).sec, i32::MAX);
        assert_eq!(Duration::from_secs_f64(f64::NAN), Duration::ZERO);
    }

    #[test]
    fn seconds_f64() {
        assert_eq!(Time::from_secs_f64(12.25), Time { sec: 12, nanosec: 250_000_000 });
        assert_eq!(Time::from_secs_f64(-0.5), Time { sec: -1, nanosec: 500_000_000 });
        // 0.1 s is not exact in binary; rounding to the nearest nanosecond must still give 1e8.
        assert_eq!(Duration::from_secs_f64(0.1), Duration { sec: 0, nanosec: 100_000_000 });
        assert!((Time::new(3, 271_828_183).to_secs_f64() - 3.271828183).abs() < 1e-12);
        assert_eq!(Time::new(-1, 500_000_000).to_secs_f64(), -0.5);
    }

    #[test]
    fn arithmetic_and_validate() {
        let t = Time::new(10, 900_000_000) + Duration::from_secs_f64(0.2);
        assert_eq!(t, Time::new(11, 100_000_000));
        assert_eq!(t - Time::new(12, 0), Duration::from_nanos(-900_000_000));
        assert_eq!(Duration::from(std::time::Duration::from_millis(1500)), Duration::new(1, 500_000_000));
        assert!(Time::new(0, 999_999_999).validate().is_ok());
        let err = Time::new(0, 1_000_000_000).validate().unwrap_err();
        assert_eq!(err.field(), "nanosec");
    }
}
