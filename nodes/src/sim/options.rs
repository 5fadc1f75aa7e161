//! swarm_sim's options: the command line's and the ROS parameters they become (the live ones
//! read back after `-p name:=value`).

use crate::cli::RosArgs;
use crate::driver::declare_params;
use crate::error::NodeError;
use crate::params::{as_bool, as_f64, as_i64, plan_specs, ParamSpec, ParamTable, Rule};
use ros2_client::ParameterValue;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Lockstep,
    Realtime,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
}

#[derive(Clone, Debug)]
pub struct SimOptions {
    pub mode: Mode,
    /// Run length, sim seconds.
    pub duration_s: f64,
    /// Write the RunRecord JSON here (one line).
    pub record: Option<PathBuf>,
    /// Record every step instead of every `record_interval_s`.
    pub record_every_step: bool,
    /// Keep the raw (unrounded) positions of every step in the outcome.
    pub keep_trajectory: bool,
    pub cmd_timeout: Duration,
    /// Lockstep: a step still incomplete after this long fails the run, naming the nodes that did
    /// not answer (a missing answer is re-requested every `resend`, never substituted).
    pub lockstep_timeout: Duration,
    pub startup_timeout: Duration,
    pub resend: Duration,
    /// Real-time mode step rate.
    pub rate_hz: f64,
    /// Publish `/clock` every this many steps (1: every step). Every ros2-client node's spinner
    /// subscribes `/clock`, so each sample is one delivery per node of the graph.
    pub clock_every: u64,
    /// Progress line on stderr about once a second.
    pub progress: bool,
    /// `/diagnostics` publish rate (wall clock); 0 = off.
    pub diagnostics_rate_hz: f64,
    /// The (scenario, ℓ, start) the operator asked for: a plan from the assignments that differs
    /// is refused (a stale allocator of another run on the same domain).
    pub expect: Option<(String, usize, usize)>,
    /// Take `/robot_N/cmd_vel` only from the writer of node `/robot_N/coverage_controller`.
    pub cmd_from_controller_only: bool,
    /// Batteries (`adaptive.battery` of the config): integrated per robot and published on
    /// `/robot_N/battery_state` once a simulated second. None: off.
    pub battery: Option<coverage_core::battery::BatteryModel>,
    /// Record the run's topics into this rosbag2 (MCAP) directory ([`crate::bag`]).
    pub bag: Option<PathBuf>,
    pub ros: RosArgs,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            mode: Mode::Lockstep,
            duration_s: 120.0,
            record: None,
            record_every_step: false,
            keep_trajectory: false,
            cmd_timeout: Duration::from_millis(2000),
            lockstep_timeout: Duration::from_secs(10),
            startup_timeout: Duration::from_secs(60),
            resend: Duration::from_millis(250),
            rate_hz: 50.0,
            clock_every: 1,
            progress: false,
            diagnostics_rate_hz: 2.0,
            expect: None,
            cmd_from_controller_only: true,
            battery: None,
            bag: None,
            ros: RosArgs::default(),
        }
    }
}

/// swarm_sim's ROS parameters: live rate, deadline and progress; the rest read-only (the plan's
/// facts learned from the assignments).
pub fn sim_param_table(opts: &SimOptions) -> Result<ParamTable, NodeError> {
    let record = opts.record.as_ref().map_or(String::new(), |p| p.display().to_string());
    let mut specs = vec![
        ParamSpec::live(
            "rate_hz",
            ParameterValue::Double(opts.rate_hz),
            Rule::rate_hz(1000.0),
            "real-time mode: wall-clock step rate, Hz",
        ),
        ParamSpec::live(
            "cmd_timeout_ms",
            ParameterValue::Integer(opts.cmd_timeout.as_millis().min(i64::MAX as u128) as i64),
            Rule::Integer { min: 1, max: 600_000 },
            "a robot whose cmd_vel has not arrived for this long: zero in real time; warned and re-requested in lockstep, ms",
        ),
        ParamSpec::live("progress", ParameterValue::Boolean(opts.progress), Rule::Any, "progress line on stderr"),
        ParamSpec::live(
            "diagnostics_rate_hz",
            ParameterValue::Double(opts.diagnostics_rate_hz),
            Rule::rate_hz_or_off(100.0),
            "/diagnostics publish rate (wall clock), Hz; 0 = off",
        ),
        ParamSpec::fixed("mode", ParameterValue::String(opts.mode.as_str().into()), "lockstep or realtime"),
        ParamSpec::fixed("duration_s", ParameterValue::Double(opts.duration_s), "sim seconds to run"),
        ParamSpec::fixed(
            "max_speed_mps",
            ParameterValue::Double(f64::NAN),
            "per-axis bound of the actuator box, m/s: each command is clamped to |u_x|, |u_y| <= it, so a robot flies up to sqrt(2) times it (from the assignments)",
        ),
        ParamSpec::fixed("robots", ParameterValue::Integer(-1), "team size n (from the assignments)"),
        ParamSpec::fixed("record", ParameterValue::String(record), "run record file ('' = none)"),
        ParamSpec::fixed(
            "cmd_from_controller_only",
            ParameterValue::Boolean(opts.cmd_from_controller_only),
            "take /robot_N/cmd_vel only from the writer of node /robot_N/coverage_controller \
             (false: from any writer, e.g. a test driver or teleop)",
        ),
    ];
    specs.extend(plan_specs());
    declare_params(specs, &opts.ros)
}

impl SimOptions {
    /// The live values as the table has them (flags, then `-p name:=value`).
    pub fn take_live(&mut self, table: &ParamTable) {
        self.rate_hz = table.value("rate_hz").and_then(as_f64).unwrap_or(self.rate_hz);
        self.cmd_timeout = table
            .value("cmd_timeout_ms")
            .and_then(as_i64)
            .map_or(self.cmd_timeout, |ms| Duration::from_millis(ms.max(1) as u64));
        self.progress = table.value("progress").and_then(as_bool).unwrap_or(self.progress);
        self.diagnostics_rate_hz =
            table.value("diagnostics_rate_hz").and_then(as_f64).unwrap_or(self.diagnostics_rate_hz);
        self.cmd_from_controller_only =
            table.value("cmd_from_controller_only").and_then(as_bool).unwrap_or(self.cmd_from_controller_only);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_live_values_come_from_the_table_after_the_overrides() {
        let mut opts = SimOptions { rate_hz: 20.0, ..SimOptions::default() };
        opts.ros.params = vec![
            ("cmd_timeout_ms".into(), "750".into()),
            ("progress".into(), "true".into()),
            ("diagnostics_rate_hz".into(), "0".into()),
            ("cmd_from_controller_only".into(), "false".into()),
        ];
        let table = sim_param_table(&opts).unwrap();
        opts.take_live(&table);
        assert_eq!(opts.rate_hz, 20.0, "the flag's");
        assert_eq!(opts.cmd_timeout, Duration::from_millis(750));
        assert!(opts.progress && !opts.cmd_from_controller_only);
        assert_eq!(opts.diagnostics_rate_hz, 0.0);
        opts.ros.params = vec![("rate_hz".into(), "0".into())];
        assert!(sim_param_table(&opts).is_err(), "a rate must be positive");
    }
}
