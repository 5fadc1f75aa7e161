//! One region's density φ^j (eq 6): patches for its robots and the region's coverage status.

use clap::Parser;
use coverage_nodes::bin_support::main_with;
use coverage_nodes::cli::{parse_or_exit, shutdown_signal, ScenarioArgs};
use coverage_nodes::density_server::{run_density_server, DensityOptions};
use coverage_nodes::error::NodeError;
use coverage_nodes::plan::Selection;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "density_server", about = "Density φ of one region: /robot_N/density_patch and /region_J/status")]
struct Cli {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Region J (1-based).
    #[arg(long, value_name = "J")]
    region: usize,
}

fn main() -> ExitCode {
    let (cli, ros): (Cli, _) = parse_or_exit(std::env::args().collect());
    let region = cli.region;
    main_with(
        "density_server",
        || {
            let sel = Selection::load(&cli.scenario)?;
            if region < 1 || region > sel.regions {
                return Err(NodeError::Usage(format!("--region {region}: must be between 1 and ℓ = {}", sel.regions)));
            }
            sel.prepare()
        },
        |ctx, plan| async move {
            let r = run_density_server(&ctx, &plan, DensityOptions { region, ros }, shutdown_signal()).await;
            if let Ok(o) = &r {
                log::info!("region {region}: {} steps, {} malformed samples dropped", o.steps, o.malformed);
            }
            (ctx, r)
        },
    )
}
