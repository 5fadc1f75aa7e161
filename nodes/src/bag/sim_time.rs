//! `/diagnostics` of a recorded lockstep run: on sim time, and from the simulated state only.
//!
//! With `--bag` in lockstep, swarm_sim publishes `/diagnostics` every
//! `round(1 / (diagnostics_rate_hz · dt))` steps of sim time (and at the final step) instead of at
//! a wall-clock rate, each stamped with its step, right after the step is complete. Its values are
//! those of the live diagnostics that are functions of the simulated run: wall-clock measures
//! (`real_time_factor`, `cmd_age_ms`), the commands dropped for a step already applied
//! (`stale_dropped`: late answers to re-sent poses, as many as the timing makes) and the values the controllers report asynchronously in
//! their statuses (`qp_solves`, `qp_fallbacks`, `stale_events`, `input_age_s`, `inside_region`)
//! are left out, except that the final step's diagnostics (sent once every controller's final
//! status is in) carry each robot's solver statistics over the run (`qp_solves`, `qp_fallbacks`,
//! `qp_clamped`, `qp_solved`, `qp_almost_solved`, `qp_binding_rows_total`, `qp_max_iterations`:
//! the run record's `qp`) and the swarm's total `qp_fallbacks`. So two runs of the same plan give the same diagnostics, and the headless
//! runner gives them too ([`super::headless`]).

use crate::diagnostics::{Diagnostics, RobotHealth, SwarmHealth};
use coverage_core::cbf::CbfStats;
use coverage_core::geom::Vec2;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::diagnostic_msgs::{DiagnosticArray, KeyValue};

/// Keys of the live diagnostics that a recorded lockstep run leaves out (swarm, robot).
pub const WALL_CLOCK_KEYS: &[&str] = &[
    "real_time_factor",
    "cmd_age_ms",
    "qp_solves",
    "qp_fallbacks",
    "stale_events",
    "input_age_s",
    "inside_region",
    "stale_dropped",
];

/// What the simulator knows at a complete step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimView<'a> {
    pub step: u64,
    pub dt_s: f64,
    pub positions: &'a [Vec2],
    /// ‖u‖ applied at the previous step, per robot.
    pub speeds_mps: Vec<f64>,
    pub clamped: Vec<u64>,
    pub cmd_timeouts: Vec<u64>,
    /// (∫φ, ∫φ̂) per region, of the latest record step.
    pub zeta_parts: &'a [(f64, f64)],
    pub min_distance_m: f64,
    pub too_close_steps: u64,
    pub outside_field_steps: u64,
    /// Swarm counters: command and status timeouts, non-finite commands, malformed samples,
    /// stale commands dropped, commands from foreign writers.
    pub counters: [u64; 6],
    /// The final step: each robot's solver counts over the run.
    pub qp: Option<&'a [CbfStats]>,
}

/// Builds the sim-time diagnostics of successive steps.
#[derive(Clone, Debug, Default)]
pub struct SimTimeDiagnostics {
    inner: Diagnostics,
}

impl SimTimeDiagnostics {
    pub fn build(&mut self, v: &SimView, stamp: Time) -> DiagnosticArray {
        let n = v.positions.len();
        let at = |xs: &[u64], i: usize| xs.get(i).copied().unwrap_or(0);
        let robots: Vec<RobotHealth> = (0..n)
            .map(|i| {
                let q = v.qp.and_then(|q| q.get(i)).cloned().unwrap_or_default();
                RobotHealth {
                    position: [v.positions[i].x, v.positions[i].y],
                    speed_mps: v.speeds_mps.get(i).copied().unwrap_or(0.0),
                    cmd_age_s: None,
                    clamped: at(&v.clamped, i),
                    cmd_timeouts: at(&v.cmd_timeouts, i),
                    qp_solves: q.solves,
                    qp_fallbacks: q.fallbacks,
                    ..RobotHealth::default()
                }
            })
            .collect();
        let [cmd_timeouts, status_timeouts, nonfinite_cmds, malformed, stale_dropped, foreign_cmds] = v.counters;
        let h = SwarmHealth {
            mode: "lockstep",
            step: v.step,
            sim_time_s: v.step as f64 * v.dt_s,
            real_time_factor: f64::NAN,
            zeta_parts: v.zeta_parts.to_vec(),
            cmd_timeouts,
            status_timeouts,
            nonfinite_cmds,
            malformed,
            stale_dropped,
            foreign_cmds,
            missed_ticks: 0,
            too_close_steps: v.too_close_steps,
            min_distance_m: v.min_distance_m,
            outside_field_steps: v.outside_field_steps,
            cmd_timeout_s: f64::INFINITY,
            robots,
        };
        let mut a = self.inner.build(&h, stamp);
        let keep_qp = v.qp.is_some();
        for s in &mut a.status {
            s.values.retain(|kv| {
                !WALL_CLOCK_KEYS.contains(&kv.key.as_str())
                    || (keep_qp && (kv.key == "qp_solves" || kv.key == "qp_fallbacks"))
            });
        }
        if let Some(qp) = v.qp {
            // The rest of each robot's solver statistics (the run record's `qp`).
            for (i, q) in qp.iter().enumerate() {
                let name = format!("coverage_swarm: robot_{}", i + 1);
                if let Some(s) = a.status.iter_mut().find(|s| s.name == name) {
                    s.values.extend([
                        KeyValue::new("qp_clamped", q.clamped),
                        KeyValue::new("qp_solved", q.solved),
                        KeyValue::new("qp_almost_solved", q.almost_solved),
                        KeyValue::new("qp_binding_rows_total", q.binding_rows_total),
                        KeyValue::new("qp_max_iterations", q.max_iterations),
                    ]);
                }
            }
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use coverage_core::geom::v2;

    #[test]
    fn only_simulated_values_are_kept_and_the_final_step_adds_the_solver_counts() {
        let pos = [v2(1.0, 2.0), v2(3.0, 4.0)];
        let parts = [(1.0, 2.0)];
        let v = SimView {
            step: 25,
            dt_s: 0.02,
            positions: &pos,
            speeds_mps: vec![0.5, 0.0],
            clamped: vec![0, 1],
            cmd_timeouts: vec![0, 0],
            zeta_parts: &parts,
            min_distance_m: 2.8,
            ..SimView::default()
        };
        let mut d = SimTimeDiagnostics::default();
        let a = d.build(&v, Time::new(0, 500_000_000));
        let keys: Vec<&str> = a.status.iter().flat_map(|s| s.values.iter().map(|kv| kv.key.as_str())).collect();
        for k in WALL_CLOCK_KEYS {
            assert!(!keys.contains(k), "{k} in {keys:?}");
        }
        assert!(keys.contains(&"zeta") && keys.contains(&"speed_mps") && keys.contains(&"min_distance_m"));
        assert_eq!(a.status[3].message, "command clamped");
        let qp = [CbfStats { solves: 7, fallbacks: 1, ..Default::default() }, CbfStats::default()];
        let f = d.build(&SimView { qp: Some(&qp), ..v.clone() }, Time::new(1, 0));
        let r1: Vec<(&str, &str)> = f.status[2].values.iter().map(|kv| (kv.key.as_str(), kv.value.as_str())).collect();
        assert!(r1.contains(&("qp_solves", "7")) && r1.contains(&("qp_fallbacks", "1")), "{r1:?}");
        // Deterministic: the same view gives the same message.
        let mut d2 = SimTimeDiagnostics::default();
        assert_eq!(d2.build(&v, Time::new(0, 500_000_000)), a);
    }
}
