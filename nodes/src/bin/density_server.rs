//! One region's density φ^j (eq 6): patches for its robots and the region's coverage status.

use clap::Parser;
use coverage_nodes::bin_support::main_with;
use coverage_nodes::cli::{parse_or_exit, shutdown_signal, ScenarioArgs};
use coverage_nodes::density_server::{run_density_server, DensityOptions};
use coverage_nodes::error::NodeError;
use coverage_nodes::plan::Selection;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "density_server",
    about = "Density φ of one region: /robot_N/density_patch, /region_J/status, /region_J/density_grid"
)]
struct Cli {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Region J (1-based).
    #[arg(long, value_name = "J")]
    region: usize,
    /// /region_J/density_grid (OccupancyGrid for RViz) at most this often, wall time; 0 disables.
    #[arg(long, value_name = "HZ", default_value_t = 2.0)]
    grid_rate_hz: f64,
}

fn main() -> ExitCode {
    let (cli, ros): (Cli, _) = parse_or_exit(std::env::args().collect());
    let (region, grid_rate_hz) = (cli.region, cli.grid_rate_hz);
    main_with(
        "density_server",
        || {
            let sel = Selection::load(&cli.scenario)?;
            if !(grid_rate_hz.is_finite() && grid_rate_hz >= 0.0) {
                return Err(NodeError::Usage(format!("--grid-rate-hz {grid_rate_hz}: must be ≥ 0")));
            }
            if region < 1 || region > sel.regions {
                return Err(NodeError::Usage(format!("--region {region}: must be between 1 and ℓ = {}", sel.regions)));
            }
            sel.prepare()
        },
        |ctx, plan| async move {
            let r =
                run_density_server(&ctx, &plan, DensityOptions { region, grid_rate_hz, ros }, shutdown_signal()).await;
            if let Ok(o) = &r {
                log::info!("region {region}: {} steps, {} malformed samples dropped", o.steps, o.malformed);
            }
            (ctx, r)
        },
    )
}
