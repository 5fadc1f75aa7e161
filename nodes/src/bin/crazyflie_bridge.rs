//! Flies the mission on Crazyflies through Crazyswarm2 (hardware or `crazyflie_sim`): take-off,
//! coverage, landing; exits 0 when every robot has landed after a full mission.

use clap::Parser;
use coverage_core::config::check_run_length;
use coverage_nodes::bin_support::main_with;
use coverage_nodes::bridge::{bridge_param_table, crazyflies, run_crazyflie_bridge, BridgeOptions, PoseSource};
use coverage_nodes::cli::{parse_or_exit, shutdown_signal, ScenarioArgs};
use coverage_nodes::conv::{duration_from_secs, MAX_DURATION};
use coverage_nodes::error::NodeError;
use coverage_nodes::params::MAX_MS;
use coverage_nodes::plan::Selection;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(
    name = "crazyflie_bridge",
    about = "Crazyswarm2 backend: flies the mission's robots (take-off, coverage, landing) and streams their setpoints"
)]
struct Cli {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Crazyswarm2's crazyflies.yaml: robot N is its N-th enabled entry, initial_position its base.
    #[arg(long, value_name = "FILE")]
    crazyflies: PathBuf,
    /// Coverage time after the take-off, s (default: the config's simulation.duration_s).
    #[arg(long, value_name = "S")]
    duration_s: Option<f64>,
    /// Poses from /tf (crazyflie_sim) or from each /cfK/pose (the hardware server).
    #[arg(long, value_enum, default_value = "tf")]
    pose_source: PoseSource,
    /// Each robot's /cfK/status (the hardware server): land a robot whose battery stays below its
    /// crazyflies.yaml voltage_critical, and publish /robot_N/battery_state (default: with
    /// --pose-source pose).
    #[arg(long, value_name = "BOOL", action = clap::ArgAction::Set)]
    battery_status: Option<bool>,
    /// The dead-man limit (the controllers' --stale-after-ms): a robot whose cmd_vel is older
    /// hovers, then lands after the config's flight.hover_before_land_s (1 to 600000).
    #[arg(long, value_name = "MS", default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..=MAX_MS as u64))]
    cmd_timeout_ms: u64,
    /// How long to wait for the plan, every pose, and every controller's answer to step 0, s.
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    startup_timeout_s: f64,
    /// Write the mission's run record (as swarm_sim --record) to FILE ('' = none).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Write the flight report (altitudes, tracking errors, setpoint gaps, safety events) to FILE ('' = none).
    #[arg(long, value_name = "FILE")]
    report: Option<PathBuf>,
    /// Progress lines on stderr.
    #[arg(long, value_name = "BOOL", default_value_t = true, action = clap::ArgAction::Set)]
    progress: bool,
}

fn main() -> ExitCode {
    let (cli, ros): (Cli, _) = parse_or_exit(std::env::args().collect());
    let land = Arc::new(AtomicBool::new(false));
    let land_flag = land.clone();
    main_with(
        "crazyflie_bridge",
        move || {
            let max = MAX_DURATION.as_secs_f64();
            let s = cli.startup_timeout_s;
            if !(s.is_finite() && s > 0.0 && s <= max) {
                return Err(NodeError::Usage(format!(
                    "--startup-timeout-s {s:?}: must be a number of seconds in (0, {max}]"
                )));
            }
            let sel = Selection::load(&cli.scenario)?;
            let dt = sel.dt_s();
            let d = cli.duration_s.unwrap_or(sel.config.simulation.duration_s);
            if !(d.is_finite() && d >= dt) {
                return Err(NodeError::Usage(format!("--duration-s {d:?}: must be at least one step ({dt} s)")));
            }
            check_run_length("--duration-s", d, dt, sel.robots).map_err(|e| NodeError::Usage(e.to_string()))?;
            let flight = sel.config.flight.clone().ok_or_else(|| {
                NodeError::Usage(format!(
                    "--config {}: has no `flight` section (altitudes, take-off, geofence): a vehicle backend needs \
                     one (see config/arena.yaml)",
                    cli.scenario.config.display()
                ))
            })?;
            let path = cli.crazyflies.display().to_string();
            let cfs = crazyflies::load(&cli.crazyflies).map_err(|e| NodeError::Usage(format!("--crazyflies: {e}")))?;
            if cfs.len() != sel.robots {
                return Err(NodeError::Usage(format!(
                    "--crazyflies {path}: {} enabled robots, but scenario '{}' has {} (robot N is the N-th enabled \
                     entry)",
                    cfs.len(),
                    sel.scenario,
                    sel.robots
                )));
            }
            let bases = sel.config.bases(sel.start, sel.robots);
            crazyflies::check_against(&cfs, &bases, sel.start, &path)
                .map_err(|e| NodeError::Usage(format!("--crazyflies: {e}")))?;
            let opts = BridgeOptions {
                crazyflies: cfs,
                crazyflies_path: path,
                flight,
                field: sel.config.field(),
                collision_distance_m: sel.config.control.cbf.collision_distance_m,
                duration_s: d,
                pose_source: cli.pose_source,
                battery_status: cli.battery_status.unwrap_or(cli.pose_source == PoseSource::Pose),
                world_frame: coverage_nodes::bridge::WORLD_FRAME.into(),
                cmd_timeout: Duration::from_millis(cli.cmd_timeout_ms),
                startup_timeout: duration_from_secs(s),
                cmd_from_controller_only: true,
                resend: Duration::from_millis(250),
                progress: cli.progress,
                expect: Some((sel.scenario.clone(), sel.regions, sel.start)),
                record: cli.record.clone().filter(|p| !p.as_os_str().is_empty()),
                report: cli.report.clone().filter(|p| !p.as_os_str().is_empty()),
                land_request: land_flag,
                ros,
            };
            bridge_param_table(&opts)?;
            Ok(opts)
        },
        |ctx, opts| async move {
            // The first signal lands every robot; a second one ends the node at once.
            let shutdown = async move {
                shutdown_signal().await;
                log::warn!("shutdown signal: landing every robot (a second signal stops at once)");
                land.store(true, Ordering::SeqCst);
                shutdown_signal().await;
            };
            let r = run_crazyflie_bridge(&ctx, opts, shutdown).await;
            let r = match r {
                Ok(o) if o.completed && o.failure.is_none() => Ok(o),
                Ok(o) => Err(NodeError::Run(format!(
                    "the mission did not complete: {}",
                    o.failure.clone().unwrap_or_else(|| "stopped before every robot landed".into())
                ))),
                Err(e) => Err(e),
            };
            (ctx, r)
        },
    )
}
