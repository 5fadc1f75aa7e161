//! `/diagnostics` (diagnostic_msgs/DiagnosticArray) from swarm_sim: the run's health in a standard
//! type that `ros2 topic echo`, rqt_robot_monitor and rclpy scripts (scripts/monitor.py) decode.
//!
//! One status per publish for the swarm (`coverage_swarm: swarm`), per region
//! (`coverage_swarm: region_J`) and per robot (`coverage_swarm: robot_N`, hardware_id `robot_N`).
//! Values are decimal strings under fixed keys (README "Monitoring"). A robot's level is WARN while
//! something went wrong since the previous publish (a cmd_vel timeout, a QP fallback, a stale-input
//! event, a clamped command) or its last cmd_vel is older than the command timeout; else OK.

use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use coverage_msgs::std_msgs::Header;

/// One robot's counters and latest state as swarm_sim knows them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobotHealth {
    pub position: [f64; 2],
    /// ‖u‖ of the command applied at the last step, m/s.
    pub speed_mps: f64,
    /// Wall time since its last cmd_vel arrived (None: none yet), s.
    pub cmd_age_s: Option<f64>,
    pub clamped: u64,
    pub cmd_timeouts: u64,
    /// From its controller's latest status (zero until one arrives).
    pub qp_solves: u64,
    pub qp_fallbacks: u64,
    pub stale_events: u64,
    pub input_age_s: f64,
    pub inside_region: bool,
}

/// The swarm-wide part.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SwarmHealth {
    pub mode: &'static str,
    pub step: u64,
    pub sim_time_s: f64,
    pub real_time_factor: f64,
    /// (∫φ, ∫φ̂) over H per region; ζ^j = ∫φ / ∫φ̂.
    pub zeta_parts: Vec<(f64, f64)>,
    pub cmd_timeouts: u64,
    pub status_timeouts: u64,
    pub nonfinite_cmds: u64,
    pub malformed: u64,
    pub stale_dropped: u64,
    /// `cmd_vel` samples from writers that are not the robot's controller.
    pub foreign_cmds: u64,
    pub missed_ticks: u64,
    /// Steps at which some pair of robots was closer than D, and the smallest distance seen.
    pub too_close_steps: u64,
    pub min_distance_m: f64,
    /// Steps at which some robot was outside the field.
    pub outside_field_steps: u64,
    pub cmd_timeout_s: f64,
    pub robots: Vec<RobotHealth>,
}

impl SwarmHealth {
    /// ζ of the whole swarm and per region (0 where a region has no model mass yet).
    pub fn zeta(&self) -> (f64, Vec<f64>) {
        coverage_core::world::zeta(&self.zeta_parts)
    }
}

/// Builds successive DiagnosticArrays, remembering the counters of the previous one (for WARN).
#[derive(Clone, Debug, Default)]
pub struct Diagnostics {
    prev: Vec<RobotHealth>,
}

impl Diagnostics {
    pub fn build(&mut self, h: &SwarmHealth, stamp: Time) -> DiagnosticArray {
        let (zeta, per) = h.zeta();
        let mut status = Vec::with_capacity(1 + per.len() + h.robots.len());
        let trouble = h.cmd_timeouts + h.status_timeouts + h.nonfinite_cmds + h.malformed + h.missed_ticks;
        let unsafe_steps = h.too_close_steps + h.outside_field_steps;
        status.push(DiagnosticStatus {
            level: if unsafe_steps > 0 {
                DiagnosticStatus::ERROR
            } else if trouble > 0 {
                DiagnosticStatus::WARN
            } else {
                DiagnosticStatus::OK
            },
            name: "coverage_swarm: swarm".into(),
            message: format!("{} mode, step {}, ζ = {zeta:.4}", h.mode, h.step),
            hardware_id: String::new(),
            values: vec![
                KeyValue::new("mode", h.mode),
                KeyValue::new("step", h.step),
                KeyValue::new("sim_time_s", h.sim_time_s),
                KeyValue::new("real_time_factor", h.real_time_factor),
                KeyValue::new("zeta", zeta),
                KeyValue::new("robots", h.robots.len()),
                KeyValue::new("regions", per.len()),
                KeyValue::new("cmd_timeouts", h.cmd_timeouts),
                KeyValue::new("status_timeouts", h.status_timeouts),
                KeyValue::new("clamped", h.robots.iter().map(|r| r.clamped).sum::<u64>()),
                KeyValue::new("nonfinite_cmds", h.nonfinite_cmds),
                KeyValue::new("malformed", h.malformed),
                KeyValue::new("stale_dropped", h.stale_dropped),
                KeyValue::new("foreign_cmds", h.foreign_cmds),
                KeyValue::new("missed_ticks", h.missed_ticks),
                KeyValue::new("qp_fallbacks", h.robots.iter().map(|r| r.qp_fallbacks).sum::<u64>()),
                KeyValue::new("too_close_steps", h.too_close_steps),
                KeyValue::new("min_distance_m", h.min_distance_m),
                KeyValue::new("outside_field_steps", h.outside_field_steps),
            ],
        });
        for (j, (z, (num, den))) in per.iter().zip(&h.zeta_parts).enumerate() {
            status.push(DiagnosticStatus {
                level: DiagnosticStatus::OK,
                name: format!("coverage_swarm: region_{}", j + 1),
                message: format!("ζ = {z:.4}"),
                hardware_id: format!("region_{}", j + 1),
                values: vec![
                    KeyValue::new("zeta", z),
                    KeyValue::new("density_integral", num),
                    KeyValue::new("model_integral", den),
                ],
            });
        }
        self.prev.resize(h.robots.len(), RobotHealth::default());
        for (i, (r, p)) in h.robots.iter().zip(&self.prev).enumerate() {
            let mut why = Vec::new();
            if r.cmd_timeouts > p.cmd_timeouts {
                why.push("cmd_vel timeout");
            }
            if r.qp_fallbacks > p.qp_fallbacks {
                why.push("QP fallback");
            }
            if r.stale_events > p.stale_events {
                why.push("stale input");
            }
            if r.clamped > p.clamped {
                why.push("command clamped");
            }
            if r.cmd_age_s.is_some_and(|a| a > h.cmd_timeout_s) {
                why.push("no recent cmd_vel");
            }
            let age = r.cmd_age_s.map_or(String::from("nan"), |a| (a * 1e3).to_string());
            status.push(DiagnosticStatus {
                level: if why.is_empty() { DiagnosticStatus::OK } else { DiagnosticStatus::WARN },
                name: format!("coverage_swarm: robot_{}", i + 1),
                message: if why.is_empty() { "ok".into() } else { why.join(", ") },
                hardware_id: format!("robot_{}", i + 1),
                values: vec![
                    KeyValue::new("x", r.position[0]),
                    KeyValue::new("y", r.position[1]),
                    KeyValue::new("speed_mps", r.speed_mps),
                    KeyValue::new("cmd_age_ms", age),
                    KeyValue::new("clamped", r.clamped),
                    KeyValue::new("cmd_timeouts", r.cmd_timeouts),
                    KeyValue::new("qp_solves", r.qp_solves),
                    KeyValue::new("qp_fallbacks", r.qp_fallbacks),
                    KeyValue::new("stale_events", r.stale_events),
                    KeyValue::new("input_age_s", r.input_age_s),
                    KeyValue::new("inside_region", r.inside_region),
                ],
            });
        }
        self.prev = h.robots.clone();
        DiagnosticArray { header: Header::new(stamp, ""), status }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value<'a>(s: &'a DiagnosticStatus, key: &str) -> &'a str {
        &s.values.iter().find(|kv| kv.key == key).unwrap_or_else(|| panic!("{key} in {}", s.name)).value
    }

    fn health() -> SwarmHealth {
        SwarmHealth {
            mode: "lockstep",
            step: 50,
            sim_time_s: 1.0,
            real_time_factor: 8.0,
            zeta_parts: vec![(1.0, 4.0), (3.0, 4.0)],
            cmd_timeout_s: 2.0,
            robots: vec![
                RobotHealth { position: [1.0, 2.0], speed_mps: 0.5, cmd_age_s: Some(0.01), ..Default::default() },
                RobotHealth { clamped: 3, qp_fallbacks: 1, ..Default::default() },
            ],
            ..Default::default()
        }
    }

    #[test]
    fn one_status_per_swarm_region_and_robot_with_zeta() {
        let mut d = Diagnostics::default();
        let a = d.build(&health(), Time::new(1, 0));
        let names: Vec<&str> = a.status.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "coverage_swarm: swarm",
                "coverage_swarm: region_1",
                "coverage_swarm: region_2",
                "coverage_swarm: robot_1",
                "coverage_swarm: robot_2"
            ]
        );
        assert_eq!(value(&a.status[0], "zeta"), "0.5"); // (1 + 3) / (4 + 4)
        assert_eq!(value(&a.status[1], "zeta"), "0.25");
        assert_eq!(value(&a.status[2], "zeta"), "0.75");
        assert_eq!(value(&a.status[0], "clamped"), "3");
        assert_eq!(value(&a.status[3], "speed_mps"), "0.5");
        assert_eq!(value(&a.status[3], "cmd_age_ms"), "10");
        assert_eq!(value(&a.status[4], "cmd_age_ms"), "nan");
        assert_eq!(a.header.stamp, Time::new(1, 0));
        for s in &a.status {
            coverage_msgs::Validate::validate(s).unwrap();
        }
    }

    #[test]
    fn robots_warn_only_while_their_counters_grow() {
        let mut d = Diagnostics::default();
        let h = health();
        let a = d.build(&h, Time::ZERO);
        assert_eq!(a.status[3].level, DiagnosticStatus::OK);
        assert_eq!(a.status[4].level, DiagnosticStatus::WARN);
        assert_eq!(a.status[4].message, "QP fallback, command clamped");
        // Nothing new since: OK again.
        let a = d.build(&h, Time::ZERO);
        assert_eq!(a.status[4].level, DiagnosticStatus::OK);
        let mut h2 = h.clone();
        h2.robots[0].cmd_age_s = Some(2.5);
        h2.robots[0].stale_events = 1;
        let a = d.build(&h2, Time::ZERO);
        assert_eq!(a.status[3].level, DiagnosticStatus::WARN);
        assert_eq!(a.status[3].message, "stale input, no recent cmd_vel");
        assert_eq!(a.status[0].level, DiagnosticStatus::OK);
        h2.cmd_timeouts = 1;
        assert_eq!(d.build(&h2, Time::ZERO).status[0].level, DiagnosticStatus::WARN);
    }
}
