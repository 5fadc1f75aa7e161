//! The QoS of every topic (ros2-client's subscription default is best-effort: never rely on it).
//!
//! - [`latched`]: reliable, transient-local, keep-last `depth` — `/swarm/region_assignments`
//!   (one sample per region; late joiners must get all of them).
//! - [`stream`]: reliable, volatile, keep-last 16 — every per-step stream (`/clock`, poses,
//!   patches, statuses, cmd_vel). Reliable because the lockstep mode must not lose a step's
//!   message; keep-last bounds the writer's history so a slow reader in real-time mode costs
//!   memory for 16 samples at most; `WhenFull::Wait(100 ms)` (the ros2-client default) so a full
//!   send window blocks briefly rather than dropping silently. A reliable writer also matches
//!   best-effort readers (e.g. `ros2 topic echo` with sensor QoS).
//! - [`display`]: reliable, volatile, keep-last 1 — `/swarm/markers` (republished at a few Hz: a
//!   slow display gets the newest sample, never a backlog).
//! - [`sampled`]: best-effort, volatile, keep-last `depth` — swarm_viz's reader of `/swarm/poses`,
//!   drained a few times a second: the sim's writer needs no acknowledgements from it, and a lost
//!   sample only coarsens a trajectory.
//! - [`command`]: reliable, volatile, keep-last 1 — the task_allocator's reader of
//!   `/swarm/targets`, whose writers are outside the project (`ros2 topic pub`, rclpy): it
//!   matches their default writers (reliable, volatile) and latched ones, and keeps the newest
//!   map only.
//! - [`service`]: reliable, volatile, keep-last 10 — a service's request and reply topics (rmw's
//!   default for services).
//! - `latched(1)` — `/region_J/density_grid`: RViz's Map display (transient local by default) and
//!   late subscribers get the latest grid at once.

use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::QosProfile;

/// Depth of the per-step streams.
pub const STREAM_DEPTH: usize = 16;

/// Reliable, volatile, keep-last 16.
pub fn stream() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: STREAM_DEPTH })
}

/// Reliable, transient-local, keep-last `depth` (≥ 1).
pub fn latched(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: depth.max(1) })
}

/// Reliable, volatile, keep-last 1 (a reader of commands from outside).
pub fn command() -> QosProfile {
    display()
}

/// Reliable, volatile, keep-last 1.
pub fn display() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// Best-effort, volatile, keep-last `depth` (≥ 1).
/// A service's request and reply topics, as rmw's default for services: reliable, volatile,
/// keep-last 10.
pub fn service() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

pub fn sampled(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: depth.max(1) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reliable_volatile_and_assignments_latched() {
        let s = stream();
        assert!(matches!(s.reliability, Reliability::Reliable { .. }));
        assert_eq!(s.durability, Durability::Volatile);
        assert_eq!(s.history, History::KeepLast { depth: STREAM_DEPTH });
        let l = latched(3);
        assert!(matches!(l.reliability, Reliability::Reliable { .. }));
        assert_eq!(l.durability, Durability::TransientLocal);
        assert_eq!(l.history, History::KeepLast { depth: 3 });
        assert_eq!(latched(0).history, History::KeepLast { depth: 1 });
        let d = display();
        assert!(matches!(d.reliability, Reliability::Reliable { .. }));
        assert_eq!(d.durability, Durability::Volatile);
        assert_eq!(d.history, History::KeepLast { depth: 1 });
        let s = sampled(64);
        assert_eq!(s.reliability, Reliability::BestEffort);
        assert_eq!(s.durability, Durability::Volatile);
        assert_eq!(s.history, History::KeepLast { depth: 64 });
    }
}
