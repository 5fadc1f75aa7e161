//! Layer 1 on the paper's setup (Section VI-A/B): Table 3 totals from the default target
//! sets, M-ACO against the exhaustive optimum, and invariants of K-means and the regions.

use coverage_core::kmeans::kmeans;
use coverage_core::maco::{efficiency, exhaustive_optimum, maco, AllocationProblem, MacoParams};
use coverage_core::region::{build_regions, total_area, Region};
use coverage_core::targets::{
    clustered_targets, uniform_targets, ClusteredSpec, PAPER_KMEANS_SEED, PAPER_UNIFORM_SEED,
};
use coverage_core::{v2, Field, GridCell, Vec2};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

use coverage_core::targets::{
    PAPER_RADII_HETEROGENEOUS as HETEROGENEOUS, PAPER_RADII_HOMOGENEOUS as HOMOGENEOUS,
    PAPER_TABLE3_CLUSTERED as PAPER_C, PAPER_TABLE3_UNIFORM as PAPER_U,
};

fn field() -> Field {
    Field { min: v2(-0.5, -0.5), max: v2(19.5, 19.5), grid_size: 1.0 }
}

fn regions(targets: &[GridCell], l: usize) -> Vec<Region> {
    let f = field();
    let pts: Vec<Vec2> = targets.iter().map(|c| f.cell_centre(*c)).collect();
    let km = kmeans(&pts, l, &f, PAPER_KMEANS_SEED);
    assert!(km.converged);
    build_regions(&f, targets, &km.labels, l)
}

fn bases(s: u64) -> Vec<Vec2> {
    use rand::Rng;
    let mut r = coverage_core::rng::rng(0, 1_000 + s);
    (0..6).map(|_| v2(-0.5 + 20.0 * r.random::<f64>(), -0.5 + 20.0 * r.random::<f64>())).collect()
}

fn problem(rs: &[Region], b: &[Vec2], radii: &[f64]) -> AllocationProblem {
    AllocationProblem {
        region_areas: rs.iter().map(|r| r.area).collect(),
        region_centroids: rs.iter().map(|r| r.centroid).collect(),
        robot_bases: b.to_vec(),
        robot_areas: radii.iter().map(|r| std::f64::consts::PI * r * r).collect(),
    }
}

#[test]
fn default_target_sets_reproduce_table3_totals() {
    let f = field();
    let hu = uniform_targets(&f, 80, PAPER_UNIFORM_SEED);
    let hc = clustered_targets(&f, &ClusteredSpec::paper());
    for (name, cells, paper) in [("H^u", &hu, PAPER_U), ("H^c", &hc, PAPER_C)] {
        assert_eq!(cells.len(), 80);
        let totals: Vec<f64> = (1..=6).map(|l| total_area(&regions(cells, l))).collect();
        for (l, (t, p)) in totals.iter().zip(paper).enumerate() {
            assert!((t - p).abs() <= 0.06 * p, "{name} ℓ={}: {t} vs paper {p}", l + 1);
        }
    }
    // The paper's observation: clustering condenses H^c far more than H^u.
    let drop = |cells: &[GridCell]| total_area(&regions(cells, 1)) - total_area(&regions(cells, 6));
    assert!(drop(&hc) > 2.0 * drop(&hu));
}

#[test]
fn maco_is_near_the_optimum_on_the_paper_scenarios() {
    let f = field();
    let hu = uniform_targets(&f, 80, PAPER_UNIFORM_SEED);
    let hc = clustered_targets(&f, &ClusteredSpec::paper());
    for (name, cells, radii) in [("A", &hu, HOMOGENEOUS), ("B", &hc, HOMOGENEOUS), ("C", &hc, HETEROGENEOUS)] {
        let (mut sum, mut equal, mut runs) = (0.0, 0, 0);
        for l in 1..=6 {
            let rs = regions(cells, l);
            for s in 0..8 {
                let p = problem(&rs, &bases(s), &radii);
                let a = maco(&p, &MacoParams::paper(s));
                let o = exhaustive_optimum(&p).unwrap();
                assert_eq!(a.region_of_robot.len(), 6);
                assert!((0..l).all(|j| a.region_of_robot.contains(&j)));
                assert_eq!(a.efficiency, efficiency(&p, &a.region_of_robot));
                assert!(a.efficiency <= o.efficiency);
                sum += a.efficiency / o.efficiency;
                equal += (a.efficiency == o.efficiency) as usize;
                runs += 1;
            }
        }
        let mean = sum / runs as f64;
        assert!(mean >= 0.97, "scenario {name}: mean ε ratio {mean}");
        assert!(equal * 10 >= runs * 7, "scenario {name}: optimum found {equal}/{runs}");
    }
}

#[test]
fn homogeneous_one_to_one_optimum_is_the_shortest_assignment() {
    // ℓ = n = 6 with identical robots: every allocation is a permutation with the same
    // numerator, so the ε optimum is the permutation of least total distance (Section VI-B-2).
    let hc = clustered_targets(&field(), &ClusteredSpec::paper());
    let rs = regions(&hc, 6);
    for s in 0..5 {
        let b = bases(s);
        let p = problem(&rs, &b, &HOMOGENEOUS);
        let mut best = (f64::INFINITY, vec![]);
        let mut perm: Vec<usize> = (0..6).collect();
        permute(&mut perm, 0, &mut |q| {
            let d: f64 = q.iter().enumerate().map(|(i, &j)| (b[i] - rs[j].centroid).norm()).sum();
            if d < best.0 - 1e-12 {
                best = (d, q.to_vec());
            }
        });
        assert_eq!(exhaustive_optimum(&p).unwrap().region_of_robot, best.1);
    }
}

fn permute(v: &mut Vec<usize>, k: usize, f: &mut impl FnMut(&[usize])) {
    if k == v.len() {
        f(v);
        return;
    }
    for i in k..v.len() {
        v.swap(k, i);
        permute(v, k + 1, f);
        v.swap(k, i);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, rng_seed: RngSeed::Fixed(2), ..ProptestConfig::default() })]

    #[test]
    fn kmeans_and_regions_invariants(seed in 0u64..10_000, count in 1usize..120, l in 1usize..10) {
        let f = field();
        let cells = uniform_targets(&f, count, seed);
        let l = l.min(count);
        let pts: Vec<Vec2> = cells.iter().map(|c| f.cell_centre(*c)).collect();
        let km = kmeans(&pts, l, &f, seed);
        prop_assert!(km.converged);
        prop_assert_eq!(km.labels.len(), count);
        for j in 0..l {
            prop_assert!(km.labels.contains(&j), "cluster {} empty", j);
        }
        // Fixed point: each point is nearest (ties → lower index) to its own centroid.
        for (i, p) in pts.iter().enumerate() {
            let d = |j: usize| (p - km.centroids[j]).norm_squared();
            let own = km.labels[i];
            prop_assert!((0..l).all(|j| d(own) < d(j) || (d(own) == d(j) && own <= j)));
        }
        let rs = build_regions(&f, &cells, &km.labels, l);
        prop_assert_eq!(rs.iter().map(|r| r.grids.len()).sum::<usize>(), count);
        for r in &rs {
            // The hull holds its squares: area at least theirs, every square centre inside,
            // and it lies in the field.
            prop_assert!(r.area >= r.grids.len() as f64 - 1e-9);
            prop_assert!(r.area <= f.area() + 1e-9);
            for &g in &r.grids {
                prop_assert!(r.hull.contains(f.cell_centre(cells[g])));
            }
            prop_assert!(f.contains(r.centroid));
            prop_assert!(r.grids.windows(2).all(|w| w[0] < w[1]));
        }
    }
}
