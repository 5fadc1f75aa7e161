//! Layer 1: publishes the latched region assignments of the selected scenario / ℓ / start.

use clap::Parser;
use coverage_nodes::allocator::{run_task_allocator, AllocatorOptions};
use coverage_nodes::bin_support::main_with;
use coverage_nodes::cli::{parse_or_exit, shutdown_signal, ScenarioArgs};
use coverage_nodes::plan::Selection;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(name = "task_allocator", about = "Layer 1 (K-means, hulls, M-ACO) → latched /swarm/region_assignments")]
struct Cli {
    #[command(flatten)]
    scenario: ScenarioArgs,
}

fn main() -> ExitCode {
    let (cli, ros): (Cli, _) = parse_or_exit(std::env::args().collect());
    main_with(
        "task_allocator",
        || Selection::load(&cli.scenario)?.prepare(),
        |ctx, plan| async move {
            let r = run_task_allocator(&ctx, &plan, AllocatorOptions { ros }, shutdown_signal()).await;
            (ctx, r)
        },
    )
}
