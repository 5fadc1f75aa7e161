//! Adaptive layer 1, headless: online re-allocation after robot loss and return.

use coverage_core::adaptive::{
    carry_states, carry_states_fresh, normalise_targets, run_adaptive, run_adaptive_holes, EventKind, HolesChange,
    Layer1Inputs, Reallocator, RobotEvent, UNASSIGNED,
};
use coverage_core::config::Config;
use coverage_core::density::DensityState;
use coverage_core::experiment::{layer1_plan, prepare, run_one};
use coverage_core::geom::{GridCell, Vec2};
use std::collections::BTreeSet;
use std::path::Path;

fn paper() -> Config {
    let mut c = Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("config/paper.yaml")).unwrap();
    c.allocation.maco.iterations = 200;
    c
}

fn adaptive(mut c: Config) -> Config {
    c.adaptive.reallocation.enabled = true;
    c
}

const SC: &str = "clustered-heterogeneous";

#[test]
fn without_events_and_reallocation_the_run_is_the_paper_run_bit_for_bit() {
    let c = paper();
    let sc = prepare(&c, SC, &[3]).unwrap();
    let r = run_one(&c, &sc, 3, 4, 6.0);
    for reallocation in [false, true] {
        let a = run_adaptive(&adaptive(c.clone()), &sc, 3, 4, 6.0, &[], reallocation);
        assert_eq!(a.zeta, r.samples.zeta, "reallocation {reallocation}");
        assert_eq!(a.travel_m, r.travel_m);
        assert_eq!(a.min_distance_m.to_bits(), r.min_distance_m.to_bits());
        assert!(a.plans.is_empty(), "nobody lost: no new plan");
    }
}

/// The first start whose plan has a region with exactly one robot, and that robot.
fn lone_robot(c: &Config, sc: &coverage_core::experiment::PreparedScenario, l: usize) -> (usize, usize) {
    for s in 0..c.start_count() {
        let p = layer1_plan(c, sc, l, s);
        if let Some(j) = (0..l).find(|&j| p.robots_of(j).len() == 1) {
            return (s, p.robots_of(j)[0]);
        }
    }
    panic!("no start with a lone robot");
}

#[test]
fn a_lost_robot_is_reallocated_after_the_documented_time_and_its_region_is_covered_again() {
    let c = adaptive(paper());
    let sc = prepare(&c, SC, &[3]).unwrap();
    let (start, lost) = lone_robot(&c, &sc, 3);
    let events = [RobotEvent { t_s: 10.0, robot: lost, kind: EventKind::Lost }];
    let with = run_adaptive(&c, &sc, 3, start, 60.0, &events, true);
    let without = run_adaptive(&c, &sc, 3, start, 60.0, &events, false);
    assert!(without.plans.is_empty());
    assert_eq!(with.plans.len(), 1, "{:?}", with.plans);
    let (t, version, l, members) = with.plans[0];
    let lost_after = c.adaptive.reallocation.lost_after_s;
    // Last heard at the step before 10 s: lost once silent for more than lost_after_s.
    assert!(t > 10.0 - 0.02 + lost_after && t <= 10.0 + lost_after + 0.02, "re-allocated at {t}");
    assert_eq!((version, l, members), (2, 3, 5));
    // Before the loss both runs are the same run; afterwards the re-allocated team keeps ζ lower.
    let k10 = with.t_s.iter().position(|&x| x >= 10.0).unwrap();
    assert_eq!(with.zeta[..k10], without.zeta[..k10]);
    let end_with = *with.zeta.last().unwrap();
    let end_without = *without.zeta.last().unwrap();
    assert!(end_with < end_without - 0.01, "ζ(60 s): {end_with} with, {end_without} without re-allocation");
    assert!(with.min_distance_m >= c.control.cbf.collision_distance_m - 1e-9);
}

#[test]
fn fewer_robots_than_regions_merge_regions_and_returning_robots_restore_them() {
    let c = adaptive(paper());
    let sc = prepare(&c, SC, &[3]).unwrap();
    let ev = |t_s, robot, kind| RobotEvent { t_s, robot, kind };
    use EventKind::*;
    // Four of six lost at 5 s: two members, ℓ' = 2; all back at 20 s: ℓ = 3 again.
    let mut events: Vec<RobotEvent> = (0..4).map(|i| ev(5.0, i, Lost)).collect();
    events.extend((0..4).map(|i| ev(20.0, i, Returned)));
    let r = run_adaptive(&c, &sc, 3, 0, 40.0, &events, true);
    let cfg = &c.adaptive.reallocation;
    assert_eq!(r.plans.len(), 2, "{:?}", r.plans);
    assert_eq!((r.plans[0].1, r.plans[0].2, r.plans[0].3), (2, 2, 2));
    assert_eq!((r.plans[1].1, r.plans[1].2, r.plans[1].3), (3, 3, 6));
    // Back only after the rejoin streak (hysteresis).
    assert!(r.plans[1].0 >= 20.0 + cfg.rejoin_after_s - 1e-9, "{:?}", r.plans);
    assert!(r.zeta.iter().all(|z| z.is_finite() && (0.0..=1.0).contains(z)));
    assert!(r.min_distance_m >= c.control.cbf.collision_distance_m - 1e-9);
}

#[test]
fn the_reallocator_merges_regions_from_current_positions_and_keeps_every_grid_once() {
    let c = adaptive(paper());
    let sc = prepare(&c, SC, &[3]).unwrap();
    let plan = layer1_plan(&c, &sc, 3, 0);
    let inputs = Layer1Inputs {
        field: c.field(),
        targets: sc.targets.clone(),
        kmeans_seed: c.allocation.kmeans_seed,
        maco: c.allocation.maco.clone(),
        regions: 3,
    };
    let cfg = &c.adaptive.reallocation;
    let mut re = Reallocator::new(inputs, plan.clone(), sc.partitions[&3].models.clone(), cfg, 0.0);
    // Robots 1 and 2 keep reporting; the others fall silent at 0.
    let pos: Vec<Vec2> = plan.bases.iter().map(|b| b * 0.5).collect();
    let mut t = 0.0;
    let mut got = None;
    while t < 10.0 && got.is_none() {
        re.heard(0, t);
        re.heard(1, t);
        got = re.poll(t, &pos).cloned();
        t += 0.02;
    }
    let p = got.expect("a new plan");
    assert_eq!((p.version, p.l()), (2, 2));
    assert!(p.region_of_robot[0] < 2 && p.region_of_robot[1] < 2 && p.region_of_robot[0] != p.region_of_robot[1]);
    assert!(p.region_of_robot[2..].iter().all(|&j| j == UNASSIGNED));
    let mut grids: Vec<usize> = p.regions.iter().flat_map(|r| r.grids.clone()).collect();
    grids.sort_unstable();
    assert_eq!(grids, (0..sc.targets.len()).collect::<Vec<_>>());
    // No change of membership: no new plan, however often it is polled.
    for _ in 0..100 {
        re.heard(0, t);
        re.heard(1, t);
        assert!(re.poll(t, &pos).is_none());
        t += 0.02;
    }
}

#[test]
fn phi_is_carried_over_to_a_new_partition_where_old_regions_covered_it() {
    let c = paper();
    let sc = prepare(&c, SC, &[1, 3]).unwrap();
    let old: Vec<DensityState> = sc.partitions[&3]
        .models
        .iter()
        .map(|m| {
            // Half of φ̂ everywhere, as if every cell had been sensed to half its importance.
            let v: Vec<f64> = m.phi_hat.iter().map(|h| h * 0.5).collect();
            DensityState::with_values(m.clone(), &v, 100)
        })
        .collect();
    let new = carry_states(&old, &sc.partitions[&1].models, c.field().min, 100);
    assert_eq!(new.len(), 1);
    let m = new[0].model();
    let (mut carried, mut fresh) = (0, 0);
    for (i, &h) in m.phi_hat.iter().enumerate() {
        if h <= 0.0 {
            continue;
        }
        let v = new[0].value(i);
        if (v - 0.5 * h).abs() <= 1e-12 * h {
            carried += 1;
        } else {
            assert_eq!(v, h, "cell {i}: neither carried nor fresh");
            fresh += 1;
        }
    }
    // The merged hull covers the old hulls and the ground between them.
    assert!(carried > 0 && fresh > 0, "carried {carried}, fresh {fresh}");
    assert_eq!(new[0].step_index(), 100);
    let (a, b) = new[0].coverage_integrals();
    assert!(a < b && a > 0.45 * b, "every targeted cell lies in an old region: ∫φ = {a}, ∫φ̂ = {b}");
}

fn reallocator(c: &Config, sc: &coverage_core::experiment::PreparedScenario, start: usize) -> Reallocator {
    let plan = layer1_plan(c, sc, 3, start);
    let inputs = Layer1Inputs {
        field: c.field(),
        targets: sc.targets.clone(),
        kmeans_seed: c.allocation.kmeans_seed,
        maco: c.allocation.maco.clone(),
        regions: 3,
    };
    Reallocator::new(inputs, plan, sc.partitions[&3].models.clone(), &c.adaptive.reallocation, 0.0)
}

#[test]
fn replacing_the_holes_reclusters_reallocates_from_positions_and_carries_phi_on_kept_squares_only() {
    let c = paper();
    let sc = prepare(&c, SC, &[3]).unwrap();
    let mut re = reallocator(&c, &sc, 0);
    let old_targets: BTreeSet<GridCell> = sc.targets.iter().copied().collect();
    let new_targets = c.targets("uniform").unwrap();
    let old: Vec<DensityState> = re
        .current_partition()
        .models
        .iter()
        .map(|m| DensityState::with_values(m.clone(), &m.phi_hat.iter().map(|h| h * 0.5).collect::<Vec<_>>(), 100))
        .collect();
    let pos: Vec<Vec2> = re.plan().bases.iter().map(|b| b * 0.5).collect();
    let (p, fresh) = re.retarget(12.0, &new_targets, &pos).unwrap();
    let p = p.clone();
    assert_eq!((p.version, p.l()), (2, 3));
    let want = normalise_targets(&c.field(), &new_targets).unwrap();
    assert_eq!(re.targets(), &want[..]);
    assert_eq!(p.targets, want.iter().map(|&g| c.field().cell_centre(g)).collect::<Vec<_>>());
    let mut grids: Vec<usize> = p.regions.iter().flat_map(|r| r.grids.clone()).collect();
    grids.sort_unstable();
    assert_eq!(grids, (0..want.len()).collect::<Vec<_>>(), "every new grid in exactly one region");
    assert!((0..3).all(|j| !p.robots_of(j).is_empty()), "{:?}", p.region_of_robot);
    // M-ACO from the positions, not the bases: the same as reallocate() from `pos`.
    let from_pos = coverage_core::adaptive::reallocate(&p, &p.regions, &[true; 6], &pos, &c.allocation.maco);
    assert_eq!(from_pos.region_of_robot, p.region_of_robot);
    assert_eq!(fresh, want.iter().filter(|g| !old_targets.contains(g)).copied().collect::<BTreeSet<_>>());
    let kept = want.len() - fresh.len();
    assert!(kept > 0 && !fresh.is_empty(), "the two sets share {kept} squares");
    // φ: half of φ̂ on the squares targeted before and now; φ̂ on the new squares.
    let models = re.current_partition().models.clone();
    let new = carry_states_fresh(&old, &models, &c.field(), 100, &fresh);
    let f = c.field();
    let (mut on_kept, mut on_fresh) = (0, 0);
    for (st, m) in new.iter().zip(&models) {
        for &cell in &m.target_cells {
            let i = cell as usize;
            let (ix, iy) = (i as u32 % m.geom.nx as u32, i as u32 / m.geom.nx as u32);
            let q = Vec2::new(
                m.geom.origin[0] + (ix as f64 + 0.5) * m.geom.res,
                m.geom.origin[1] + (iy as f64 + 0.5) * m.geom.res,
            );
            let g = GridCell {
                ix: ((q.x - f.min.x) / f.grid_size).floor() as i32,
                iy: ((q.y - f.min.y) / f.grid_size).floor() as i32,
            };
            let (v, h) = (st.value(i), m.phi_hat[i]);
            if fresh.contains(&g) {
                assert_eq!(v, h, "new square {g:?} starts at φ̂");
                on_fresh += 1;
            } else {
                assert!(old_targets.contains(&g));
                assert!((v - 0.5 * h).abs() <= 1e-12 * h, "kept square {g:?}: φ {v}, φ̂ {h}");
                on_kept += 1;
            }
        }
    }
    assert!(on_kept > 0 && on_fresh > 0, "kept cells {on_kept}, fresh cells {on_fresh}");
}

#[test]
fn a_bad_replacement_set_is_refused_by_reason_and_changes_nothing() {
    let c = paper();
    let sc = prepare(&c, SC, &[3]).unwrap();
    let mut re = reallocator(&c, &sc, 0);
    let before = re.plan().clone();
    let pos = before.bases.clone();
    let g = |ix, iy| GridCell { ix, iy };
    let cases: Vec<(Vec<GridCell>, &str)> = vec![
        (vec![], "no targeted grid"),
        (vec![g(0, 0), g(20, 3)], "grid (20, 3) is outside"),
        (vec![g(-1, 0)], "grid (-1, 0) is outside"),
        (vec![g(4, 5), g(1, 1), g(4, 5)], "grid (4, 5) is given twice"),
    ];
    for (set, why) in cases {
        let e = re.retarget(5.0, &set, &pos).unwrap_err();
        assert!(e.to_string().contains(why), "{e}");
    }
    assert!(re.retarget(5.0, &[g(1, 1)], &pos[..3]).unwrap_err().to_string().contains("3 positions for 6 robots"));
    assert_eq!(re.plan(), &before);
    assert_eq!(re.targets(), &sc.targets[..]);
    // One grid only: ℓ' = 1, every robot in it.
    let (p, _) = re.retarget(5.0, &[g(7, 7)], &pos).unwrap();
    assert_eq!((p.version, p.l()), (2, 1));
    assert!(p.region_of_robot.iter().all(|&j| j == 0));
}

#[test]
fn headless_holes_replaced_mid_run_are_monitored_and_ignored_holes_recover() {
    let c = paper();
    let sc = prepare(&c, SC, &[3]).unwrap();
    let targets = c.targets("uniform").unwrap();
    let change = |replace| HolesChange { t_s: 10.0, targets: targets.clone(), replace };
    let with = run_adaptive_holes(&c, &sc, 3, 0, 40.0, &[], false, Some(&change(true)));
    let without = run_adaptive_holes(&c, &sc, 3, 0, 40.0, &[], false, Some(&change(false)));
    let k10 = with.t_s.iter().position(|&x| x >= 10.0).unwrap();
    assert_eq!(with.zeta[..k10], without.zeta[..k10], "the same run before the change");
    assert_eq!(with.plans.len(), 1, "{:?}", with.plans);
    let (t, version, l, members) = with.plans[0];
    assert!((t - 10.0).abs() < 1e-9 && (version, l, members) == (2, 3, 6), "{:?}", with.plans);
    assert!(without.plans.is_empty());
    let (a, b) = (*with.zeta.last().unwrap(), *without.zeta.last().unwrap());
    assert!(a < b - 0.05, "ζ(40 s) of the new holes: {a} monitored, {b} ignored");
    assert!(with.zeta.iter().chain(&without.zeta).all(|z| z.is_finite() && (0.0..=1.0).contains(z)));
    assert!(with.min_distance_m >= c.control.cbf.collision_distance_m - 1e-9);
    // No change of holes: the plain run.
    let plain = run_adaptive(&c, &sc, 3, 0, 12.0, &[], false);
    let none = run_adaptive_holes(&c, &sc, 3, 0, 12.0, &[], false, None);
    assert_eq!(plain.zeta, none.zeta);
}
