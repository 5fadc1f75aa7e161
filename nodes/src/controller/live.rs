//! The controller's parameters seen from its core, without I/O: the values it learns from an
//! accepted assignment, the live changes it takes, and the staleness check's period.

use super::core::{Accepted, ControllerCore, GainOverrides};
use crate::params::{as_f64, as_i64};
use coverage_core::coverage::ControllerParams;
use ros2_client::ParameterValue;
use std::time::Duration;

/// How often the staleness check runs for a limit: five times per limit, 5–100 ms apart.
pub fn stale_check_period(stale_after: Duration) -> Duration {
    (stale_after / 5).clamp(Duration::from_millis(5), Duration::from_millis(100))
}

/// The parameters an accepted assignment sets (besides the plan's, [`crate::params::plan_values`]):
/// the hardware facts it plans, and the gains in force (`params`) once known.
pub fn learned(acc: &Accepted, params: Option<ControllerParams>) -> Vec<(&'static str, ParameterValue)> {
    let mut v = vec![
        ("radius_m", acc.radius_m),
        ("collision_distance_m", acc.params.cbf.collision_distance_m),
        ("max_speed_mps", acc.params.cbf.max_speed_mps),
    ];
    if let Some(p) = params {
        v.extend([("approach_gain_per_s", p.approach_gain), ("barrier_gain", p.cbf.barrier_gain)]);
    }
    v.into_iter().map(|(name, x)| (name, ParameterValue::Double(x))).collect()
}

/// A live parameter's accepted new value: a gain or the staleness limit changes. Returns the
/// staleness check's new period when the limit changed.
pub fn on_param(core: &mut ControllerCore, name: &str, value: &ParameterValue) -> Option<Duration> {
    match (name, as_f64(value), as_i64(value)) {
        ("approach_gain_per_s", Some(x), _) => {
            core.set_gains(GainOverrides { approach_gain_per_s: Some(x), barrier_gain: None })
        }
        ("barrier_gain", Some(x), _) => {
            core.set_gains(GainOverrides { approach_gain_per_s: None, barrier_gain: Some(x) })
        }
        ("stale_after_ms", _, Some(ms)) => {
            core.stale_after = Duration::from_millis(ms.max(1) as u64);
            return Some(stale_check_period(core.stale_after));
        }
        _ => {}
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{HardwareFacts, PoseSource, SyncPolicy};

    fn core() -> ControllerCore {
        let (stale, facts, gains) = (Duration::from_millis(500), HardwareFacts::default(), GainOverrides::default());
        ControllerCore::new(1, PoseSource::Swarm, SyncPolicy::Step, 50, stale, facts, gains)
    }

    #[test]
    fn the_stale_check_runs_five_times_per_limit_within_bounds() {
        assert_eq!(stale_check_period(Duration::from_millis(250)), Duration::from_millis(50));
        assert_eq!(stale_check_period(Duration::from_millis(10)), Duration::from_millis(5));
        assert_eq!(stale_check_period(Duration::from_secs(10)), Duration::from_millis(100));
    }

    #[test]
    fn live_values_change_the_limit_and_the_gains() {
        let mut c = core();
        assert_eq!(on_param(&mut c, "stale_after_ms", &ParameterValue::Integer(250)), Some(Duration::from_millis(50)));
        assert_eq!(c.stale_after, Duration::from_millis(250));
        assert_eq!(on_param(&mut c, "stale_after_ms", &ParameterValue::Integer(0)), Some(Duration::from_millis(5)));
        assert_eq!(c.stale_after, Duration::from_millis(1), "at least 1 ms");
        assert_eq!(on_param(&mut c, "barrier_gain", &ParameterValue::Double(3.0)), None);
        assert_eq!(on_param(&mut c, "other", &ParameterValue::Double(3.0)), None);
        assert_eq!(c.stale_after, Duration::from_millis(1));
        // The gains apply once the assignment is in.
        let (_, _, plan) = crate::test_support::paper(3, 0);
        let msgs = crate::assignment::assignment_messages(&plan, Default::default());
        let a = msgs.iter().find(|m| m.robot_ids.contains(&1)).unwrap();
        let acc = c.on_assignment(a).unwrap().expect("robot 1's");
        assert_eq!(c.params().unwrap().cbf.barrier_gain, 3.0);
        on_param(&mut c, "approach_gain_per_s", &ParameterValue::Double(0.25));
        let p = c.params().unwrap();
        assert_eq!((p.approach_gain, p.cbf.barrier_gain), (0.25, 3.0));
        let got = learned(&acc, c.params());
        let names: Vec<&str> = got.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, ["radius_m", "collision_distance_m", "max_speed_mps", "approach_gain_per_s", "barrier_gain"]);
        assert_eq!(got[0].1, ParameterValue::Double(acc.radius_m));
        assert_eq!(got[3].1, ParameterValue::Double(0.25));
        assert_eq!(learned(&acc, None).len(), 3);
    }
}
