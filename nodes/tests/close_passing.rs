//! The safety filter at its limit over DDS: `config/close-passing/swap.yaml` (two groups of robots
//! cross the whole field head on) in lockstep, every node a task on domain 132. Every step's
//! positions equal the headless run's, no pair is closer than D at any step, the barrier rows do
//! bind, and the record's solver counts (binding rows, fallbacks) are the headless run's.

mod common;

use common::*;
use coverage_core::config::Config;
use coverage_core::experiment::{build_world, run_one};
use coverage_core::world::min_pairwise_distance;
use coverage_nodes::plan::Selection;
use coverage_nodes::sim::SimOptions;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robots_crossing_head_on_over_dds_keep_d_and_equal_the_headless_run() {
    coverage_nodes::cli::init_logging();
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/close-passing/swap.yaml");
    let mut cfg = Config::load(&path).expect("config/close-passing/swap.yaml");
    // Long enough for the groups to meet mid-field; every step in the record.
    let duration = 14.0;
    cfg.simulation.duration_s = duration;
    cfg.simulation.record_interval_s = cfg.simulation.dt_s;
    let (l, start) = (2, 0);
    let d = cfg.control.cbf.collision_distance_m;
    let plan = Arc::new(Selection::new(cfg.clone(), "swap", Some(l), start).unwrap().prepare().unwrap());
    let opts = SimOptions { keep_trajectory: true, record_every_step: true, ..SimOptions::default() };
    let run = run_system(132, plan.clone(), opts, Duration::from_secs(60), |_| async {}).await;
    let sim = &run.sim;
    assert!(sim.completed);
    let steps = (duration / cfg.simulation.dt_s).round() as u64;
    assert_eq!(sim.steps, steps);
    assert_eq!((sim.cmd_timeouts, sim.status_timeouts, sim.too_close_steps), (0, 0, 0));

    // Every step: the headless world's positions, and every pair at least D apart.
    let (bases, a) = plan.allocate();
    let mut w = build_world(&cfg, &plan.prepared, l, &bases, &a);
    assert_eq!(sim.trajectory.len() as u64, steps + 1);
    let mut closest = f64::INFINITY;
    for (k, ps) in sim.trajectory.iter().enumerate() {
        for (p, q) in ps.iter().zip(w.positions()) {
            assert!((p - q).norm() <= 1e-9, "step {k}: DDS and headless differ");
        }
        let m = min_pairwise_distance(ps);
        assert!(m >= d, "step {k}: two robots {m} m apart, closer than D = {d}");
        closest = closest.min(m);
        if (k as u64) < steps {
            w.step();
        }
    }
    // The whole record equals the headless one (engine and wall time aside): the binding rows
    // and fallbacks reported over DDS are the headless run's.
    let reference = run_one(&cfg, &plan.prepared, l, start, duration);
    let mut same = sim.record.clone();
    same.engine = reference.engine.clone();
    same.wall_time_s = reference.wall_time_s;
    assert_eq!(same, reference);
    let binding: u64 = sim.record.qp.iter().map(|q| q.binding_rows_total).sum();
    let fallbacks: u64 = sim.record.qp.iter().map(|q| q.fallbacks).sum();
    let solved: u64 = sim.record.qp.iter().map(|q| q.solved).sum();
    eprintln!(
        "swap over DDS: closest {closest:.4} m (D = {d}), {binding} binding barrier rows in {solved} Clarabel solves, \
         {fallbacks} fallbacks"
    );
    assert!(binding > 0 && solved > 0, "the groups must meet: the barrier rows bind");
    assert!(closest < 2.0 * d, "the groups pass within 2D ({closest} m)");
    assert!((sim.record.min_distance_m - closest).abs() <= 1e-9, "the record's minimum is every step's");
}
