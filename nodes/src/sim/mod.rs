//! `swarm_sim`: the robots' kinematics ṗ = u, the simulation clock and the run record.
//!
//! It learns the plan (team, bases, regions, step, actuator box) from the allocator's
//! assignments, then runs. Lockstep (default): at step k it publishes `/swarm/poses`, `/clock`
//! and every `/robot_N/pose` (stamp k·dt), then waits for every robot's `/robot_N/cmd_vel`
//! stamped k·dt and, at the record-interval steps, every region's `/region_J/status` of step k
//! (the logic is [`SimCore`]: the same kinematics as the headless `World`, hence the same
//! trajectory as `run_one`). Step 0 is re-sent every `resend` until everyone has answered it
//! once (start-up: late subscribers miss volatile samples), within `startup_timeout`; after the
//! last step its poses are re-sent once more so every controller reports its final solver counts.
//!
//! `/clock` goes out with every step's poses, or every `clock_every` steps. In real-time mode it
//! goes out half a period after the step's poses instead: every ros2-client node's spinner
//! subscribes `/clock`, so a sample sent with the poses would wake every process of the graph just
//! when the density servers and controllers are working on the step.
//!
//! Real-time: steps on a wall timer of `1/rate_hz` (tokio interval with
//! `MissedTickBehavior::Skip`: a late tick is not bursted to catch up; the missed ticks are
//! counted and sim time falls behind wall time) using the latest command per robot.

pub mod core;
pub mod gate;
pub mod run;

pub use self::core::{SimCore, SimOutcome, SimSetupError, Suspect, Wait};
pub use self::run::{BagHook, Phase, SimInput, SimNode};

use crate::cli::RosArgs;
use crate::driver::{drive, NodeDecl};
use crate::error::NodeError;
use crate::params::{as_bool, as_f64, as_i64, plan_specs, ParamSpec, ParamTable, Rule};
use crate::topics;
use ros2_client::{Context, ParameterValue};
use std::future::Future;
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
    let mut t = ParamTable::new(specs, opts.ros.use_sim_time);
    t.apply_overrides(&opts.ros.params)?;
    Ok(t)
}

/// Runs the simulation until the duration is reached (or `shutdown`), then writes the record.
pub async fn run_swarm_sim(
    ctx: &Context,
    mut opts: SimOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<SimOutcome, NodeError> {
    let table = sim_param_table(&opts)?;
    // The live values as the table has them (flags, then `-p name:=value`).
    opts.rate_hz = table.value("rate_hz").and_then(as_f64).unwrap_or(opts.rate_hz);
    opts.cmd_timeout = table
        .value("cmd_timeout_ms")
        .and_then(as_i64)
        .map_or(opts.cmd_timeout, |ms| Duration::from_millis(ms.max(1) as u64));
    opts.progress = table.value("progress").and_then(as_bool).unwrap_or(opts.progress);
    opts.diagnostics_rate_hz = table.value("diagnostics_rate_hz").and_then(as_f64).unwrap_or(opts.diagnostics_rate_hz);
    opts.cmd_from_controller_only =
        table.value("cmd_from_controller_only").and_then(as_bool).unwrap_or(opts.cmd_from_controller_only);
    let record = opts.record.clone();
    // swarm_sim is the /clock source: it runs on wall time.
    let decl = NodeDecl::new(&opts.ros, topics::node_name(topics::SWARM_SIM_NODE), table).on_wall_time();
    if let Some(dir) = opts.bag.as_ref().filter(|d| d.exists()) {
        return Err(NodeError::Usage(format!(
            "--bag {}: already exists (a bag directory is never overwritten); choose another or remove it",
            dir.display()
        )));
    }
    let hook = opts.bag.clone().map(|dir| BagHook { ctx: ctx.clone(), dir, handed: Default::default() });
    let mut node = SimNode::new(opts);
    if let Some(h) = &hook {
        node = node.with_bag(h.clone());
    }
    let out = drive(ctx, decl, node, shutdown).await.and_then(|r| r);
    // The bag ends whatever the run's outcome: after a complete run once it has all of it.
    let bag = hook.and_then(|h| h.handed.lock().unwrap_or_else(|e| e.into_inner()).take());
    if let Some(b) = bag {
        let (completed, steps) = out.as_ref().map_or((false, 0), |o| (o.completed, o.steps));
        let recorded = b.finish(completed, steps).await;
        let out = out?;
        recorded?;
        if let Some(path) = &record {
            write_record(path, &out.record)?;
        }
        return Ok(out);
    }
    let out = out?;
    if let Some(path) = &record {
        write_record(path, &out.record)?;
    }
    Ok(out)
}

/// The run record as one JSON line.
pub fn write_record(path: &std::path::Path, record: &coverage_core::record::RunRecord) -> Result<(), NodeError> {
    let mut s = serde_json::to_string(record).map_err(|e| NodeError::Run(format!("record: {e}")))?;
    s.push('\n');
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| NodeError::Run(format!("creating {}: {e}", dir.display())))?;
    }
    std::fs::write(path, s).map_err(|e| NodeError::Run(format!("writing {}: {e}", path.display())))?;
    log::info!("wrote the run record to {}", path.display());
    Ok(())
}
