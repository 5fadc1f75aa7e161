//! Layer 1 on the paper's setup: Table 3 (region areas from K-means), M-ACO against the
//! exhaustive optimum on 50 random base sets, and M-ACO timing.
//!
//! `cargo run -p coverage-core --release --example table3 [-- table|stats|timing|search]`
//! (no argument: table, stats and timing). `search` re-runs the seed/recipe search that
//! picked the defaults in `targets.rs`.

use coverage_core::kmeans::kmeans;
use coverage_core::maco::{exhaustive_optimum, maco, AllocationProblem, MacoParams};
use coverage_core::region::{build_regions, total_area, Region};
use coverage_core::targets::{
    clustered_targets, uniform_targets, ClusteredSpec, PAPER_KMEANS_SEED, PAPER_UNIFORM_SEED,
};
use coverage_core::{v2, Field, GridCell, Vec2};
use std::time::Instant;

use coverage_core::targets::{
    PAPER_RADII_HETEROGENEOUS as HETEROGENEOUS, PAPER_RADII_HOMOGENEOUS as HOMOGENEOUS,
    PAPER_TABLE3_CLUSTERED as PAPER_C, PAPER_TABLE3_UNIFORM as PAPER_U,
};

fn field() -> Field {
    Field { min: v2(-0.5, -0.5), max: v2(19.5, 19.5), grid_size: 1.0 }
}

fn regions(targets: &[GridCell], l: usize, kseed: u64) -> Vec<Region> {
    let f = field();
    let pts: Vec<Vec2> = targets.iter().map(|c| f.cell_centre(*c)).collect();
    let km = kmeans(&pts, l, &f, kseed);
    assert!(km.converged);
    build_regions(&f, targets, &km.labels, l)
}

fn totals(targets: &[GridCell], kseed: u64) -> [f64; 6] {
    let mut t = [0.0; 6];
    for (l, tl) in (1..=6).zip(t.iter_mut()) {
        *tl = total_area(&regions(targets, l, kseed));
    }
    t
}

/// Σ_ℓ squared relative error against the paper's totals.
fn err(t: &[f64; 6], paper: &[f64; 6]) -> f64 {
    t.iter().zip(paper).map(|(a, b)| ((a - b) / b).powi(2)).sum()
}

/// Bases uniform in F for start `s` (the same recipe as the config layer's `random_bases`).
fn bases(seed: u64, s: usize, n: usize) -> Vec<Vec2> {
    use rand::Rng;
    let f = field();
    let mut r = coverage_core::rng::rng(seed, 1_000 + s as u64);
    (0..n)
        .map(|_| {
            v2(f.min.x + r.random::<f64>() * (f.max.x - f.min.x), f.min.y + r.random::<f64>() * (f.max.y - f.min.y))
        })
        .collect()
}

fn problem(rs: &[Region], b: &[Vec2], radii: &[f64]) -> AllocationProblem {
    AllocationProblem {
        region_areas: rs.iter().map(|r| r.area).collect(),
        region_centroids: rs.iter().map(|r| r.centroid).collect(),
        robot_bases: b.to_vec(),
        robot_areas: radii.iter().map(|r| std::f64::consts::PI * r * r).collect(),
    }
}

fn table() {
    let f = field();
    let hu = uniform_targets(&f, 80, PAPER_UNIFORM_SEED);
    let hc = clustered_targets(&f, &ClusteredSpec::paper());
    println!(
        "Table 3 (K-means seed {PAPER_KMEANS_SEED}; H^u seed {PAPER_UNIFORM_SEED}; H^c {:?})",
        ClusteredSpec::paper()
    );
    for (name, cells, paper) in [("H^u", &hu, PAPER_U), ("H^c", &hc, PAPER_C)] {
        println!("{name}:");
        for l in 1..=6 {
            let rs = regions(cells, l, PAPER_KMEANS_SEED);
            let areas: Vec<String> = rs.iter().map(|r| format!("{:.1}", r.area)).collect();
            println!(
                "  l={l}: total {:6.1} (paper {:6.1})  regions [{}]",
                total_area(&rs),
                paper[l - 1],
                areas.join(", ")
            );
        }
    }
    for (name, cells) in [("H^u", &hu), ("H^c", &hc)] {
        println!("{name} grids:");
        for iy in (0..20).rev() {
            let row: String = (0..20).map(|ix| if cells.contains(&GridCell { ix, iy }) { '#' } else { '.' }).collect();
            println!("  {row}");
        }
    }
}

fn stats() {
    let f = field();
    let hu = uniform_targets(&f, 80, PAPER_UNIFORM_SEED);
    let hc = clustered_targets(&f, &ClusteredSpec::paper());
    let scenarios = [
        ("A: H^u homogeneous", &hu, HOMOGENEOUS),
        ("B: H^c homogeneous", &hc, HOMOGENEOUS),
        ("C: H^c heterogeneous", &hc, HETEROGENEOUS),
    ];
    println!("M-ACO (Table 2, seed = start index) vs exhaustive optimum, 50 base sets (seed 0):");
    let (mut all_eq, mut all_n, mut all_worst, mut all_sum) = (0, 0, f64::INFINITY, 0.0);
    for (name, cells, radii) in scenarios {
        for l in 1..=6 {
            let rs = regions(cells, l, PAPER_KMEANS_SEED);
            let (mut eq, mut sum, mut worst) = (0, 0.0, f64::INFINITY);
            for s in 0..50 {
                let p = problem(&rs, &bases(0, s, 6), &radii);
                let a = maco(&p, &MacoParams::paper(s as u64));
                let o = exhaustive_optimum(&p).expect("n = 6");
                let ratio = a.efficiency / o.efficiency;
                if a.efficiency == o.efficiency {
                    eq += 1;
                }
                sum += ratio;
                worst = worst.min(ratio);
            }
            println!("  {name} l={l}: equal {eq}/50, mean ratio {:.6}, worst ratio {:.6}", sum / 50.0, worst);
            all_eq += eq;
            all_n += 50;
            all_sum += sum;
            all_worst = all_worst.min(worst);
        }
    }
    println!(
        "  overall: equal {all_eq}/{all_n}, mean ratio {:.6}, worst ratio {:.6}",
        all_sum / all_n as f64,
        all_worst
    );
}

fn timing() {
    let f = field();
    let hc = clustered_targets(&f, &ClusteredSpec::paper());
    for l in [1, 4, 6] {
        let rs = regions(&hc, l, PAPER_KMEANS_SEED);
        let p = problem(&rs, &bases(0, 0, 6), &HETEROGENEOUS);
        let reps = 20;
        let t0 = Instant::now();
        for s in 0..reps {
            std::hint::black_box(maco(&p, &MacoParams::paper(s)));
        }
        println!("n=6 l={l}: {:.2} ms per maco call (Table 2)", t0.elapsed().as_secs_f64() * 1e3 / reps as f64);
        let t0 = Instant::now();
        std::hint::black_box(exhaustive_optimum(&p));
        println!("n=6 l={l}: {:.3} ms per exhaustive optimum", t0.elapsed().as_secs_f64() * 1e3);
    }
    // n = 8, ℓ = 6 exhaustive (1.7M assignments).
    let rs = regions(&hc, 6, PAPER_KMEANS_SEED);
    let p = problem(&rs, &bases(0, 0, 8), &[2.0; 8]);
    let t0 = Instant::now();
    std::hint::black_box(exhaustive_optimum(&p));
    println!("n=8 l=6: {:.1} ms per exhaustive optimum", t0.elapsed().as_secs_f64() * 1e3);
    // Large: n = 1000 robots on a 130 m field with 20% targeted grids, ℓ = 170, M = 10.
    let big = Field { min: v2(0.0, 0.0), max: v2(130.0, 130.0), grid_size: 1.0 };
    let cells = uniform_targets(&big, 3380, 1);
    let pts: Vec<Vec2> = cells.iter().map(|c| big.cell_centre(*c)).collect();
    let t0 = Instant::now();
    let km = kmeans(&pts, 170, &big, 0);
    let rs = build_regions(&big, &cells, &km.labels, 170);
    println!(
        "large: K-means + hulls (m=3380, l=170) {:.0} ms, {} iterations",
        t0.elapsed().as_secs_f64() * 1e3,
        km.iterations
    );
    use rand::Rng;
    let mut r = coverage_core::rng::rng(5, 0);
    let b: Vec<Vec2> = (0..1000).map(|_| v2(r.random::<f64>() * 130.0, r.random::<f64>() * 130.0)).collect();
    let p = problem(&rs, &b, &vec![2.11; 1000]);
    let t0 = Instant::now();
    let a = maco(&p, &MacoParams { iterations: 10, ..MacoParams::paper(0) });
    println!("large: maco n=1000 l=170 N=10 M=10: {:.0} ms, eps {:.4}", t0.elapsed().as_secs_f64() * 1e3, a.efficiency);
}

fn search() {
    let f = field();
    let kseeds = 0..32u64;
    let useeds = 0..200u64;
    let cseeds = 0..100u64;
    let recipes: Vec<(f64, f64)> = [1.5, 1.75, 2.0, 2.25, 2.5, 2.75, 3.0]
        .iter()
        .flat_map(|&s| [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5].map(move |i| (s, i)))
        .collect();
    let hus: Vec<Vec<GridCell>> = useeds.clone().map(|s| uniform_targets(&f, 80, s)).collect();
    // Recipe sensitivity: median error over 50 seeds × 8 K-means seeds.
    println!("H^c recipe (spread_m, corner_inset_m): median / best error over 50 seeds x 8 K-means seeds");
    for &(spread_m, corner_inset_m) in &recipes {
        let mut e: Vec<f64> = (0..50)
            .flat_map(|seed| {
                let c = clustered_targets(&f, &ClusteredSpec { count: 80, seed, spread_m, corner_inset_m });
                (0..8).map(move |k| err(&totals(&c, k), &PAPER_C))
            })
            .collect();
        e.sort_by(f64::total_cmp);
        println!("  ({spread_m}, {corner_inset_m}): median {:.4}, best {:.4}", e[e.len() / 2], e[0]);
    }
    let (spread_m, corner_inset_m) = (ClusteredSpec::paper().spread_m, ClusteredSpec::paper().corner_inset_m);
    let hcs: Vec<Vec<GridCell>> = cseeds
        .clone()
        .map(|seed| clustered_targets(&f, &ClusteredSpec { count: 80, seed, spread_m, corner_inset_m }))
        .collect();
    println!("Seeds for recipe ({spread_m}, {corner_inset_m}):");
    let mut best = (f64::INFINITY, 0, 0, 0);
    for k in kseeds {
        let (eu, su) = hus
            .iter()
            .enumerate()
            .map(|(s, c)| (err(&totals(c, k), &PAPER_U), s as u64))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        let (ec, sc) = hcs
            .iter()
            .enumerate()
            .map(|(s, c)| (err(&totals(c, k), &PAPER_C), s as u64))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        println!("  kmeans {k}: H^u seed {su} err {eu:.5}; H^c seed {sc} err {ec:.5}");
        if eu + ec < best.0 {
            best = (eu + ec, k, su, sc);
        }
    }
    println!("best: kmeans seed {}, H^u seed {}, H^c seed {} (err {:.5})", best.1, best.2, best.3, best.0);
}

fn main() {
    match std::env::args().nth(1).as_deref() {
        Some("table") => table(),
        Some("stats") => stats(),
        Some("timing") => timing(),
        Some("search") => search(),
        _ => {
            table();
            stats();
            timing();
        }
    }
}
