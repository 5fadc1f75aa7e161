//! Headline performance figures (a `--bench` binary that prints them; not a timed test):
//! per-step cost and real-time factor of one 6-robot paper run on one core, and a 1000-robot
//! run on a proportionally larger field.
//!
//! `cargo bench --bench scale` (add `-- --quick` for a shorter 1000-robot run).

use coverage_core::config::{Config, RandomBases, TargetSetConfig, UniformSpec};
use coverage_core::experiment::{allocate_start, build_world, prepare, run_one};
use std::time::Instant;

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmHWM:")).map(|l| l.to_string()))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse::<f64>().ok()))
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() -> anyhow::Result<()> {
    // `cargo bench` passes --bench; `cargo test --all-targets` runs this binary without it.
    if !std::env::args().any(|a| a == "--bench") {
        println!("figures are printed by `cargo bench` only (no --bench argument: nothing to do)");
        return Ok(());
    }
    let quick = std::env::args().any(|a| a == "--quick");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = Config::load(&root.join("config/paper.yaml"))?;

    // 1. One 6-robot paper run (clustered heterogeneous, ℓ = 3), single thread.
    let sc = prepare(&cfg, "clustered-heterogeneous", &[3])?;
    let mut best = f64::INFINITY;
    for s in 0..5 {
        let t0 = Instant::now();
        let r = run_one(&cfg, &sc, 3, s, 120.0);
        best = best.min(t0.elapsed().as_secs_f64());
        assert!(r.min_distance_m >= 0.15 - 1e-9);
    }
    let steps = cfg.simulation.steps() as f64;
    println!("6-robot paper run (120 s, 6000 steps, records every 0.1 s): best of 5 = {best:.3} s");
    println!("  per step: {:.1} µs; real-time factor on one core: {:.0}×", best / steps * 1e6, 120.0 / best);

    // 2. 1000 robots on a field of the same area per robot (258 m × 258 m, 20 % targeted),
    //    ℓ = 200 regions (5 robots each), M-ACO with M = 20 iterations.
    let n = 1000;
    let side = 258.0;
    let mut big = cfg.clone();
    big.field.min_m = [0.0, 0.0];
    big.field.max_m = [side, side];
    let cells = (side * side) as usize;
    big.target_sets.clear();
    big.target_sets.insert(
        "uniform".into(),
        TargetSetConfig { uniform: Some(UniformSpec { count: cells / 5, seed: 1 }), ..Default::default() },
    );
    big.robot_sets.clear();
    big.robot_sets.insert("team".into(), coverage_core::config::RobotSetConfig { radii_m: vec![2.11; n] });
    big.scenarios = vec![coverage_core::config::ScenarioConfig {
        name: "big".into(),
        targets: "uniform".into(),
        robots: "team".into(),
    }];
    big.bases.random = Some(RandomBases { count: 1, seed: 5 });
    big.allocation.regions = 200;
    big.allocation.maco.iterations = 20;
    big.allocation.exhaustive_optimum = false;
    big.experiment.regions = vec![200];
    big.validate()?;
    let t0 = Instant::now();
    let bsc = prepare(&big, "big", &[200])?;
    let t_prep = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let (bases, a) = allocate_start(&big, &bsc, 200, 0);
    let t_alloc = t0.elapsed().as_secs_f64();
    let mut w = build_world(&big, &bsc, 200, &bases, &a);
    let initial_min = w.current_min_distance();
    let sim_s = if quick { 4.0 } else { 20.0 };
    let k = (sim_s / big.simulation.dt_s) as usize;
    let every = big.simulation.record_every() as usize;
    let t0 = Instant::now();
    let mut zeta = 1.0;
    for s in 1..=k {
        w.step();
        if s % every == 0 {
            zeta = w.coverage_ratio().0;
        }
    }
    let t = t0.elapsed().as_secs_f64();
    let later_min = w.current_min_distance();
    let fallbacks: u64 = w.cbf_stats().iter().map(|q| q.fallbacks).sum();
    let solved: u64 = w.cbf_stats().iter().map(|q| q.solved + q.almost_solved).sum();
    let cells: usize = bsc.partitions[&200].models.iter().map(|m| m.region_cells()).sum();
    println!(
        "1000 robots, {side} m field, {} targeted grids, ℓ = 200 ({} raster cells in regions):",
        bsc.targets.len(),
        cells
    );
    println!("  layer 1 + density models {t_prep:.2} s, M-ACO {t_alloc:.2} s");
    println!(
        "  {sim_s} s simulated in {t:.2} s on {} thread(s): {:.2} ms per step, real-time factor {:.2}×, ζ = {zeta:.3}",
        rayon::current_num_threads(),
        t / k as f64 * 1e3,
        sim_s / t,
    );
    println!(
        "  min robot distance: {initial_min:.3} m at t = 0 (random bases), {later_min:.3} m at the end, \
         {:.3} m over the run; QP solves {solved}, fallbacks {fallbacks}",
        w.min_distance()
    );
    println!("  peak RSS {:.0} MiB", peak_rss_mib());
    Ok(())
}
