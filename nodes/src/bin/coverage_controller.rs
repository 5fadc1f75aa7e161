//! One robot's coverage controller (Voronoi ∩ disc gradient, CBF-QP filter).

use clap::Parser;
use coverage_nodes::bin_support::main_with;
use coverage_nodes::cli::{parse_or_exit, shutdown_signal};
use coverage_nodes::controller::{
    controller_param_table, run_coverage_controller, ControllerOptions, PoseSource, SyncPolicy, STATUS_EVERY,
};
use coverage_nodes::error::NodeError;
use coverage_nodes::params::MAX_MS;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(
    name = "coverage_controller",
    about = "Robot N's controller: patch + poses → /robot_N/cmd_vel (its region, radius and gains come from its assignment)"
)]
struct Cli {
    /// Robot N (1-based).
    #[arg(long, value_name = "N")]
    robot: usize,
    /// Wall time after which a missing own pose / patch makes the robot command zero (once);
    /// 1 to 600000.
    #[arg(long, value_name = "MS", default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..=MAX_MS as u64))]
    stale_after_ms: u64,
    /// Positions from the density patch (patch), from /swarm/poses (swarm), or own from /robot_N/pose
    /// and the others from /swarm/poses (topic: a robot localised elsewhere). Default: patch with
    /// --sync step, swarm with --sync latest.
    #[arg(long, value_enum)]
    pose_source: Option<PoseSource>,
    /// step: answer step k once its pose and its density patch of step k are in (lockstep: the
    /// run equals the headless one). latest: answer each pose at once with the newest patch (real
    /// time: the density server is off the pose → cmd_vel path; φ is one step old).
    #[arg(long, value_enum, default_value = "step")]
    sync: SyncPolicy,
    /// A /robot_N/controller_status every STEPS steps, and whenever a counter changes.
    #[arg(long, value_name = "STEPS", default_value_t = STATUS_EVERY, value_parser = clap::value_parser!(u64).range(1..))]
    status_every: u64,
}

fn main() -> ExitCode {
    let (cli, ros): (Cli, _) = parse_or_exit(std::env::args().collect());
    let opts = ControllerOptions {
        robot: cli.robot,
        stale_after: Duration::from_millis(cli.stale_after_ms),
        pose_source: cli.pose_source.unwrap_or(match cli.sync {
            SyncPolicy::Step => PoseSource::Patch,
            SyncPolicy::Latest => PoseSource::Swarm,
        }),
        sync: cli.sync,
        status_every: cli.status_every,
        ros,
    };
    main_with(
        "coverage_controller",
        move || {
            if cli.robot < 1 || cli.robot > u32::MAX as usize {
                return Err(NodeError::Usage(format!("--robot {}: must be ≥ 1", cli.robot)));
            }
            // --stale-after-ms and every `--ros-args -p`, by their parameters' rules.
            controller_param_table(&opts)?;
            Ok(opts)
        },
        |ctx, opts| async move {
            let robot = opts.robot;
            let r = run_coverage_controller(&ctx, opts, shutdown_signal()).await;
            if let Ok(o) = &r {
                log::info!("robot {robot}: {} commands, {} stale events", o.commands, o.stale_events);
            }
            (ctx, r)
        },
    )
}
