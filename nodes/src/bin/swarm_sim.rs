//! The robots' kinematics, /clock and the run record; exits 0 when the duration is reached.

use clap::Parser;
use coverage_core::config::check_run_length;
use coverage_nodes::bin_support::main_with;
use coverage_nodes::cli::{parse_or_exit, renamed, shutdown_signal, ScenarioArgs};
use coverage_nodes::conv::{duration_from_secs, MAX_DURATION};
use coverage_nodes::error::NodeError;
use coverage_nodes::params::MAX_MS;
use coverage_nodes::plan::Selection;
use coverage_nodes::sim::{run_swarm_sim, sim_param_table, Mode, SimOptions};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(name = "swarm_sim", about = "Swarm simulator: poses, /clock, cmd_vel integration, run record")]
struct Cli {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// lockstep: reproduce the headless run exactly; realtime: a 50 Hz wall timer.
    #[arg(long, value_enum, default_value = "lockstep")]
    mode: Mode,
    /// Sim seconds to run (default: the config's simulation.duration_s); at most 1e7 steps.
    #[arg(long, value_name = "S", conflicts_with = "duration")]
    duration_s: Option<f64>,
    /// Deprecated spelling of --duration-s.
    #[arg(long, value_name = "S", hide = true)]
    duration: Option<f64>,
    /// Write the RunRecord JSON (as the headless runner does) to FILE.
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// A robot whose cmd_vel has not arrived for this long: real time commands zero; lockstep warns
    /// and keeps re-requesting the step (1 to 600000).
    #[arg(long, value_name = "MS", default_value_t = 2000, value_parser = clap::value_parser!(u64).range(1..=MAX_MS as u64))]
    cmd_timeout_ms: u64,
    /// Lockstep: a step still unanswered after this long fails the run, naming the nodes that did
    /// not answer, s (default 10, at most 86400).
    #[arg(long, value_name = "S")]
    lockstep_timeout_s: Option<f64>,
    /// Record every step (not every simulation.record_interval_s) in --record.
    #[arg(long)]
    record_every_step: bool,
    /// Record the run's topics into a rosbag2 (MCAP) directory DIR, which must not exist (''
    /// = off; see docs/bags.md). In lockstep /diagnostics then follows sim time.
    #[arg(long, value_name = "DIR")]
    bag: Option<String>,
    /// How long to wait for every node to answer step 0, s (default 60, at most 86400).
    #[arg(long, value_name = "S", conflicts_with = "startup_timeout")]
    startup_timeout_s: Option<f64>,
    /// Deprecated spelling of --startup-timeout-s.
    #[arg(long, value_name = "S", hide = true)]
    startup_timeout: Option<f64>,
    /// Real-time mode step rate, Hz (default 50; 0.01 to 1000).
    #[arg(long, value_name = "HZ", conflicts_with = "rate")]
    rate_hz: Option<f64>,
    /// Deprecated spelling of --rate-hz.
    #[arg(long, value_name = "HZ", hide = true)]
    rate: Option<f64>,
    /// Publish /clock every STEPS steps (1: every step). Each sample reaches every node (ros2-client's
    /// spinner subscribes /clock in each), so a sparser clock makes a lockstep run faster.
    #[arg(long, value_name = "STEPS", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    clock_every: u64,
    /// Progress lines on stderr (parameter `progress`).
    #[arg(long, value_name = "BOOL", default_value_t = true, action = clap::ArgAction::Set, conflicts_with = "quiet")]
    progress: bool,
    /// Deprecated: use --progress false.
    #[arg(long, hide = true)]
    quiet: bool,
}

/// Whether a run was in real time (it measured latencies).
fn opts_mode_realtime(o: &coverage_nodes::sim::SimOutcome) -> bool {
    o.record.engine == "dds-realtime"
}

fn main() -> ExitCode {
    let (cli, ros): (Cli, _) = parse_or_exit(std::env::args().collect());
    let duration_s = renamed("swarm_sim", "--duration-s", cli.duration_s, "--duration", cli.duration);
    let startup_timeout_s =
        renamed("swarm_sim", "--startup-timeout-s", cli.startup_timeout_s, "--startup-timeout", cli.startup_timeout)
            .unwrap_or(60.0);
    let rate_hz = renamed("swarm_sim", "--rate-hz", cli.rate_hz, "--rate", cli.rate).unwrap_or(50.0);
    let lockstep_timeout_s = cli.lockstep_timeout_s.unwrap_or(10.0);
    let quiet = renamed("swarm_sim", "--progress false", None, "--quiet", cli.quiet.then_some(true)).is_some();
    let opts = SimOptions {
        mode: cli.mode,
        record: cli.record.clone(),
        cmd_timeout: Duration::from_millis(cli.cmd_timeout_ms),
        startup_timeout: duration_from_secs(startup_timeout_s),
        lockstep_timeout: duration_from_secs(lockstep_timeout_s),
        record_every_step: cli.record_every_step,
        bag: cli.bag.clone().filter(|d| !d.is_empty()).map(PathBuf::from),
        rate_hz,
        clock_every: cli.clock_every,
        progress: cli.progress && !quiet,
        ros,
        ..SimOptions::default()
    };
    main_with(
        "swarm_sim",
        move || {
            let max = MAX_DURATION.as_secs_f64();
            if !(startup_timeout_s.is_finite() && startup_timeout_s > 0.0 && startup_timeout_s <= max) {
                return Err(NodeError::Usage(format!(
                    "--startup-timeout-s {startup_timeout_s:?}: must be a number of seconds in (0, {max}]"
                )));
            }
            if !(lockstep_timeout_s.is_finite() && lockstep_timeout_s > 0.0 && lockstep_timeout_s <= max) {
                return Err(NodeError::Usage(format!(
                    "--lockstep-timeout-s {lockstep_timeout_s:?}: must be a number of seconds in (0, {max}]"
                )));
            }
            // The selection only: the plan itself comes from the allocator's assignments.
            let sel = Selection::load(&cli.scenario)?;
            let dt = sel.dt_s();
            let d = duration_s.unwrap_or(sel.config.simulation.duration_s);
            if !(d.is_finite() && d >= dt) {
                return Err(NodeError::Usage(format!("--duration-s {d:?}: must be at least one step ({dt} s)")));
            }
            check_run_length("--duration-s", d, dt, sel.robots).map_err(|e| NodeError::Usage(e.to_string()))?;
            let expect = Some((sel.scenario.clone(), sel.regions, sel.start));
            let battery = sel.config.adaptive.battery.enabled.then(|| sel.config.battery_model());
            if let Some(dir) = opts.bag.as_ref().filter(|d| d.exists()) {
                return Err(NodeError::Usage(format!(
                    "--bag {}: already exists (a bag directory is never overwritten); choose another or remove it",
                    dir.display()
                )));
            }
            let opts = SimOptions { duration_s: d, expect, battery, ..opts };
            // Flags that are parameters (--rate-hz) and every `--ros-args -p`, by their rules.
            sim_param_table(&opts)?;
            Ok((sel, opts))
        },
        |ctx, (sel, opts)| async move {
            let r = run_swarm_sim(&ctx, opts, shutdown_signal()).await;
            if let Ok(o) = &r {
                if opts_mode_realtime(o) {
                    let mut all: Vec<f64> = o.latencies.iter().flatten().map(|d| d.as_secs_f64() * 1e3).collect();
                    all.sort_by(f64::total_cmp);
                    let q =
                        |p: f64| all.get(((all.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(f64::NAN);
                    log::info!(
                        "pose → cmd_vel latency over {} commands: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; {} missed ticks",
                        all.len(),
                        q(0.5),
                        q(0.99),
                        q(1.0),
                        o.missed_ticks
                    );
                }
                let z = o.record.samples.zeta.last().copied().unwrap_or(f64::NAN);
                log::info!(
                    "{} steps in {:.2} s wall ({:.1}× real time), final ζ = {z:.4}, min distance {:.4} m, \
                     {} cmd timeouts, {} clamped, {} non-finite, {} missed ticks",
                    o.steps,
                    o.wall_time.as_secs_f64(),
                    o.steps as f64 * sel.dt_s() / o.wall_time.as_secs_f64().max(1e-9),
                    o.record.min_distance_m,
                    o.cmd_timeouts,
                    o.clamped,
                    o.nonfinite_cmds,
                    o.missed_ticks
                );
            }
            (ctx, r.map(|o| o.completed))
        },
    )
}
