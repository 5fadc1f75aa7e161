//! Criterion benchmarks of layer 2: one world step of the paper's 6-robot scenario, a whole
//! 120 s run, and layer 1 (K-means + hulls + M-ACO) for one start.

use coverage_core::config::Config;
use coverage_core::experiment::{allocate_start, build_world, prepare, run_one};
use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;

fn paper() -> Config {
    Config::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper.yaml")).expect("paper config")
}

fn step(c: &mut Criterion) {
    let cfg = paper();
    let sc = prepare(&cfg, "clustered-heterogeneous", &[3]).unwrap();
    let (bases, a) = allocate_start(&cfg, &sc, 3, 0);
    let mut w = build_world(&cfg, &sc, 3, &bases, &a);
    for _ in 0..1500 {
        w.step(); // past the approach phase: robots inside their regions
    }
    c.bench_function("world_step/paper_clustered_heterogeneous_l3", |b| {
        b.iter(|| {
            black_box(w.step());
        })
    });
    c.bench_function("coverage_ratio/paper_l3", |b| b.iter(|| black_box(w.coverage_ratio())));
}

fn whole_run(c: &mut Criterion) {
    let cfg = paper();
    let sc = prepare(&cfg, "clustered-heterogeneous", &[3]).unwrap();
    let mut g = c.benchmark_group("run");
    g.sample_size(10);
    g.bench_function("paper_clustered_heterogeneous_l3_120s", |b| {
        b.iter(|| black_box(run_one(&cfg, &sc, 3, 0, 120.0)))
    });
    g.finish();
}

fn layer1(c: &mut Criterion) {
    let cfg = paper();
    c.bench_function("layer1/prepare_l3", |b| {
        b.iter(|| black_box(prepare(&cfg, "clustered-heterogeneous", &[3]).unwrap()))
    });
    let sc = prepare(&cfg, "clustered-heterogeneous", &[3]).unwrap();
    c.bench_function("layer1/maco_and_optimum_l3", |b| b.iter(|| black_box(allocate_start(&cfg, &sc, 3, 0))));
}

criterion_group!(benches, step, whole_run, layer1);
criterion_main!(benches);
