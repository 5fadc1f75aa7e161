//! Closed-loop runs of both layers, headless: safety, determinism, progress of the coverage.

use coverage_core::config::Config;
use coverage_core::experiment::{prepare, run_one};
use std::path::Path;

fn small() -> Config {
    Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/valid/small.yaml")).unwrap()
}

fn paper() -> Config {
    Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper.yaml")).unwrap()
}

#[test]
fn robots_starting_close_together_never_collide() {
    let c = small();
    let d = c.control.cbf.collision_distance_m;
    // Start 1 puts the three robots 0.2 m apart (D = 0.15 m), all heading for the same place.
    for name in ["centre-trio", "corners-trio"] {
        let sc = prepare(&c, name, &[1, 2, 3]).unwrap();
        for l in [1, 2, 3] {
            let r = run_one(&c, &sc, l, 1, 5.0);
            assert!(r.min_distance_m >= d - 1e-9, "{name} ℓ={l}: min distance {} < D = {d}", r.min_distance_m);
            let fallbacks: u64 = r.qp.iter().map(|q| q.fallbacks).sum();
            assert_eq!(fallbacks, 0, "{name} ℓ={l}: QP fell back");
        }
    }
}

#[test]
fn paper_scenarios_stay_safe_and_cover() {
    let c = paper();
    for name in ["uniform-homogeneous", "clustered-heterogeneous"] {
        let sc = prepare(&c, name, &[1, 3, 6]).unwrap();
        for l in [1, 3, 6] {
            let r = run_one(&c, &sc, l, 0, 30.0);
            assert!(r.min_distance_m >= c.control.cbf.collision_distance_m - 1e-9, "{name} ℓ={l}");
            // ζ starts at 1 (φ = φ̂) and falls as robots sense.
            assert!((r.samples.zeta[0] - 1.0).abs() < 1e-12);
            let last = *r.samples.zeta.last().unwrap();
            assert!(last < 0.95, "{name} ℓ={l}: ζ(30 s) = {last}");
            // Every robot moved, and no faster than the actuator box allows (√2 · u_max · t).
            for t in &r.travel_m {
                assert!(*t > 0.5 && *t <= 2f64.sqrt() * c.control.cbf.max_speed_mps * 30.0 + 1e-9, "{t}");
            }
            // Positions are sampled every 0.1 s.
            assert_eq!(r.samples.t_s.len(), 301);
            assert!((r.samples.t_s[1] - 0.1).abs() < 1e-9);
        }
    }
}

#[test]
fn robots_enter_their_regions() {
    let c = paper();
    let sc = prepare(&c, "clustered-heterogeneous", &[3]).unwrap();
    let r = run_one(&c, &sc, 3, 0, 40.0);
    let regions = &sc.partitions[&3].partition.regions;
    for (i, rob) in r.robots.iter().enumerate() {
        let p = coverage_core::v2(*r.samples.x[i].last().unwrap(), *r.samples.y[i].last().unwrap());
        assert!(regions[rob.region].hull.contains(p), "robot {i} at {p:?} is outside its region {}", rob.region);
    }
}

#[test]
fn same_seed_gives_identical_runs() {
    let c = paper();
    let sc = prepare(&c, "clustered-homogeneous", &[4]).unwrap();
    let mut a = run_one(&c, &sc, 4, 7, 10.0);
    let mut b = run_one(&c, &sc, 4, 7, 10.0);
    a.wall_time_s = 0.0;
    b.wall_time_s = 0.0;
    assert_eq!(a, b);
    let other = run_one(&c, &sc, 4, 8, 10.0);
    assert_ne!(a.robots, other.robots, "a different start gives different bases");
}
