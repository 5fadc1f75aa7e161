//! Batteries in the headless adaptive runner: robots fly home before they run empty, charge,
//! leave and rejoin the allocation; with batteries off the run is today's.

use coverage_core::adaptive::run_adaptive;
use coverage_core::battery::BatteryConfig;
use coverage_core::config::Config;
use coverage_core::experiment::{prepare, run_one};
use std::path::Path;

const SC: &str = "clustered-heterogeneous";

fn paper() -> Config {
    let mut c = Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper.yaml")).unwrap();
    c.allocation.maco.iterations = 200;
    c.adaptive.reallocation.enabled = true;
    c
}

/// Small batteries: 0.3 Wh (54 s of hovering), so a robot charges within a minute.
fn small(mut c: Config) -> Config {
    c.adaptive.battery = BatteryConfig { enabled: true, capacity_wh: 0.3, ..Default::default() };
    c.validate().unwrap();
    c
}

#[test]
fn batteries_off_give_todays_run_bit_for_bit() {
    let mut c = paper();
    // Present but off: nothing changes.
    c.adaptive.battery = BatteryConfig { capacity_wh: 0.3, ..Default::default() };
    let sc = prepare(&c, SC, &[3]).unwrap();
    let r = run_one(&c, &sc, 3, 2, 8.0);
    for re in [false, true] {
        let a = run_adaptive(&c, &sc, 3, 2, 8.0, &[], re);
        assert_eq!(a.zeta, r.samples.zeta);
        assert_eq!(a.travel_m, r.travel_m);
        assert!(a.battery.is_empty());
    }
    // The same battery on changes the run (so the comparison above can fail).
    let on = small(c.clone());
    let b = run_adaptive(&on, &sc, 3, 2, 60.0, &[], false);
    let r60 = run_one(&c, &sc, 3, 2, 60.0);
    assert_ne!(b.zeta, r60.samples.zeta);
}

#[test]
fn a_charging_robot_leaves_the_plan_and_comes_back() {
    let c = small(paper());
    let sc = prepare(&c, SC, &[3]).unwrap();
    let n = sc.radii.len();
    let run = run_adaptive(&c, &sc, 3, 0, 150.0, &[], true);
    // A plan without a robot (it flew home), and a later one with more members (charged, back).
    assert!(run.plans.first().is_some_and(|p| p.3 < n), "plans {:?}", run.plans);
    assert_eq!(run.plan_robots.len(), run.plans.len());
    // Every robot is left out of some plan (it flew home) and is in a later one (charged, back).
    for i in 0..n {
        let out = run.plan_robots.iter().position(|m| !m.contains(&i)).unwrap_or_else(|| panic!("robot {i} never out"));
        assert!(run.plan_robots[out..].iter().any(|m| m.contains(&i)), "robot {i} never back: {:?}", run.plan_robots);
    }
    // The re-allocations keep min_interval_s between them.
    for w in run.plans.windows(2) {
        assert!(w[1].0 - w[0].0 >= c.adaptive.reallocation.min_interval_s - 1e-9, "{:?}", run.plans);
    }
    for (i, b) in run.battery.iter().enumerate() {
        assert!(b.returns >= 1, "robot {i} never charged: {b:?}");
        assert!(b.charging_s > 0.0 && b.away_s >= b.charging_s, "robot {i}: {b:?}");
    }
    // Without re-allocation nothing is re-planned, but the robots charge all the same.
    let st = run_adaptive(&c, &sc, 3, 0, 150.0, &[], false);
    assert!(st.plans.is_empty());
    assert!(st.battery.iter().all(|b| b.returns >= 1));
}

#[test]
fn no_robot_ever_runs_empty_over_a_long_run() {
    let c = small(paper());
    let sc = prepare(&c, SC, &[3]).unwrap();
    let reserve = c.adaptive.battery.reserve_j();
    for (start, re) in [(1, true), (3, false), (5, true)] {
        let run = run_adaptive(&c, &sc, 3, start, 400.0, &[], re);
        for (i, b) in run.battery.iter().enumerate() {
            assert!(b.returns >= 3, "start {start} robot {i}: {b:?}");
            assert!(b.min_energy_j > 0.0, "start {start} robot {i} ran empty: {b:?}");
            // It lands with most of the reserve left (the CBF's delays are small here).
            assert!(b.min_landing_j > 0.5 * reserve, "start {start} robot {i}: {b:?}");
        }
        assert!(run.min_distance_m > c.control.cbf.collision_distance_m * 0.9, "{}", run.min_distance_m);
    }
}

#[test]
fn a_battery_too_small_for_the_field_is_refused_naming_the_field() {
    let mut c = paper();
    c.adaptive.battery = BatteryConfig { enabled: true, capacity_wh: 0.1, ..Default::default() };
    assert_eq!(c.validate().unwrap_err().field, "adaptive.battery.capacity_wh");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/paper.yaml")).unwrap();
    let bad = format!("{text}\nadaptive:\n  battery:\n    enabled: true\n    capacity_kwh: 1.0\n");
    assert!(Config::from_yaml(&bad).is_err(), "unknown field refused");
}
