//! CBF-QP timings: the clamp fast path, a binding case through Clarabel, and the exact solver.

use coverage_core::cbf::{filter, solve_exact, CbfParams, SolveKind};
use coverage_core::v2;
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn bench(c: &mut Criterion) {
    let prm = CbfParams::default();
    let p_i = v2(5.0, 5.0);
    // Five neighbours within 2R = 4.22 m; the one at 0.2 m straight ahead binds.
    let nbrs = [v2(5.2, 5.0), v2(4.0, 6.5), v2(7.5, 4.0), v2(5.0, 2.0), v2(3.2, 3.9)];
    let fast = v2(-0.4, 0.9); // away from every neighbour: the clamp is feasible
    let binding = v2(1.5, 0.3); // toward the near neighbour: a barrier row binds
    assert_eq!(filter(p_i, fast, &nbrs, &prm).kind, SolveKind::Clamped);
    assert_eq!(filter(p_i, binding, &nbrs, &prm).kind, SolveKind::Solved);

    let mut g = c.benchmark_group("cbf");
    g.bench_function("filter_fast_path_5_nbrs", |b| {
        b.iter(|| filter(black_box(p_i), black_box(fast), black_box(&nbrs), &prm))
    });
    g.bench_function("filter_binding_5_nbrs", |b| {
        b.iter(|| filter(black_box(p_i), black_box(binding), black_box(&nbrs), &prm))
    });
    g.bench_function("solve_exact_binding_5_nbrs", |b| {
        b.iter(|| solve_exact(black_box(p_i), black_box(binding), black_box(&nbrs), &prm))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
