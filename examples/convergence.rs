//! Raster-resolution convergence study: reruns the paper's scenarios at several raster
//! resolutions and compares ζ, travel and trajectories with the finest one.
//!
//! `cargo run --release --example convergence [-- STARTS]` prints a Markdown table.

use coverage_core::config::Config;
use coverage_core::experiment::{prepare, run_one};
use coverage_core::metrics::mean_var;
use coverage_core::record::RunRecord;
use std::time::Instant;

fn main() -> anyhow::Result<()> {
    let starts: usize = std::env::args().nth(1).map(|s| s.parse()).transpose()?.unwrap_or(5);
    let base = Config::load(std::path::Path::new("config/paper.yaml"))?;
    let resolutions = [0.05, 0.1, 0.125, 0.2, 0.25];
    let ls = [1, 3, 6];
    let scenarios = ["uniform-homogeneous", "clustered-heterogeneous"];
    let mut table: Vec<(f64, Vec<RunRecord>, f64)> = Vec::new();
    for &res in &resolutions {
        let mut c = base.clone();
        c.density.resolution_m = res;
        c.validate()?;
        let t0 = Instant::now();
        let mut recs = Vec::new();
        for sc in scenarios {
            let p = prepare(&c, sc, &ls)?;
            for &l in &ls {
                for s in 0..starts {
                    recs.push(run_one(&c, &p, l, s, c.simulation.duration_s));
                }
            }
        }
        let per_run = t0.elapsed().as_secs_f64() / recs.len() as f64;
        table.push((res, recs, per_run));
    }
    let reference = &table[0].1;
    println!(
        "Reference: {} m. {} runs per resolution ({:?} × ℓ {:?} × {starts} starts, 120 s).\n",
        resolutions[0],
        reference.len(),
        scenarios,
        ls
    );
    println!("| resolution (m) | mean steady ζ | max abs Δ steady ζ | mean abs Δ ζ(t) | mean rel Δ travel | RMS Δ position at 5 s (m) | wall per run (s) |");
    println!("|---|---|---|---|---|---|---|");
    for (res, recs, per_run) in &table {
        let steady = |r: &RunRecord| {
            let z: Vec<f64> =
                r.samples.t_s.iter().zip(&r.samples.zeta).filter(|(t, _)| **t >= 60.0).map(|(_, z)| *z).collect();
            mean_var(&z).0
        };
        let mut d_steady: Vec<f64> = Vec::new();
        let mut d_zeta = Vec::new();
        let mut d_travel = Vec::new();
        let mut d_pos = Vec::new();
        for (a, b) in recs.iter().zip(reference) {
            d_steady.push((steady(a) - steady(b)).abs());
            let dz: f64 = a.samples.zeta.iter().zip(&b.samples.zeta).map(|(x, y)| (x - y).abs()).sum::<f64>()
                / a.samples.zeta.len() as f64;
            d_zeta.push(dz);
            let ta: f64 = a.travel_m.iter().sum();
            let tb: f64 = b.travel_m.iter().sum();
            d_travel.push(((ta - tb) / tb).abs());
            let k = 50; // t = 5 s
            let sq: f64 = (0..a.samples.x.len())
                .map(|i| {
                    (a.samples.x[i][k] - b.samples.x[i][k]).powi(2) + (a.samples.y[i][k] - b.samples.y[i][k]).powi(2)
                })
                .sum::<f64>()
                / a.samples.x.len() as f64;
            d_pos.push(sq.sqrt());
        }
        let mean_steady = mean_var(&recs.iter().map(steady).collect::<Vec<_>>()).0;
        println!(
            "| {res} | {mean_steady:.4} | {:.4} | {:.4} | {:.3} | {:.4} | {per_run:.3} |",
            d_steady.iter().copied().fold(0.0, f64::max),
            mean_var(&d_zeta).0,
            mean_var(&d_travel).0,
            mean_var(&d_pos).0,
        );
    }
    Ok(())
}
