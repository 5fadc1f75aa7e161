//! The safety filter at its limit, headless: every config in `config/close-passing/` (bases swapped
//! across the field, robots started in a tight cluster), every scenario × ℓ × start of its
//! experiment: no two robots closer than D at any step (the record's minimum is over every step);
//! per layout the barrier rows bind in at least half of the runs and the closest pass is under 3 D
//! (the robots do pass close, unlike the paper's scenarios); and `swarm experiment` reports the binding rows and fallbacks in
//! `safety.md` / `safety.json`.

mod common;

use coverage_core::config::Config;
use coverage_core::config::SweepPoint;
use coverage_core::experiment::{ExperimentError, ExperimentPlan, PreparedExperiment, RunList};
use coverage_core::record::RunRecord;
use coverage_swarm::safety::SafetyReport;
use std::path::{Path, PathBuf};

fn configs() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/close-passing");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    v.sort();
    v
}

#[test]
fn close_passing_runs_keep_d_at_every_step_and_the_barriers_bind() {
    let files = configs();
    let names: Vec<String> = files.iter().map(|f| f.file_stem().unwrap().to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["cluster", "swap"], "the close-passing layouts");
    for f in &files {
        let cfg = Config::load(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let d = cfg.control.cbf.collision_distance_m;
        let plan = ExperimentPlan {
            scenarios: cfg.scenarios.iter().map(|s| s.name.clone()).collect(),
            regions: cfg.experiment.regions.clone(),
            starts: cfg.start_count(),
            duration_s: None,
        };
        let ex = PreparedExperiment::new(vec![SweepPoint { values: Default::default(), config: cfg.clone() }], &plan)
            .unwrap();
        let list = RunList::new(&plan, 1);
        let mut runs: Vec<(String, Vec<RunRecord>)> = plan.scenarios.iter().map(|s| (s.clone(), Vec::new())).collect();
        ex.run_all::<ExperimentError>(list.iter(), 2, &mut |id, r| {
            runs[id.scenario].1.push(r);
            Ok(())
        })
        .unwrap();
        let (mut layout_binding, mut layout_closest, mut runs_binding) = (0u64, f64::INFINITY, 0usize);
        let total: usize = runs.iter().map(|(_, r)| r.len()).sum();
        for (scenario, records) in &runs {
            assert_eq!(records.len(), plan.regions.len() * plan.starts);
            for r in records {
                let what = format!("{} {scenario} ℓ = {} start {}", f.display(), r.regions, r.start);
                let binding: u64 = r.qp.iter().map(|q| q.binding_rows_total).sum();
                let solved: u64 = r.qp.iter().map(|q| q.solved).sum();
                let fallbacks: u64 = r.qp.iter().map(|q| q.fallbacks).sum();
                eprintln!(
                    "{what}: min distance {:.4} m (D = {d}), {binding} binding rows in {solved} solves, {fallbacks} fallbacks",
                    r.min_distance_m
                );
                // D within the QP's feasibility tolerance (Clarabel's solutions sit on the barrier to
                // ~1e-13 m when it binds).
                assert!(r.min_distance_m >= d - 1e-9, "{what}: two robots {} m apart", r.min_distance_m);
                layout_binding += binding;
                layout_closest = layout_closest.min(r.min_distance_m);
                runs_binding += usize::from(binding > 0);
            }
        }
        // The layout tests the filter: its barriers bind, and some pass comes near D.
        let what = f.display();
        assert!(layout_binding > 0, "{what}: no barrier row ever bound: the layout does not test the filter");
        assert!(2 * runs_binding >= total, "{what}: barriers bound in only {runs_binding} of {total} runs");
        assert!(layout_closest < 3.0 * d, "{what}: closest pass {layout_closest} m, not near D");
    }
}

#[test]
fn swarm_experiment_reports_the_safety_filter() {
    let out = common::tmp("close-passing", "swap");
    let o = common::swarm(&[
        "experiment",
        "--config",
        "config/close-passing/swap.yaml",
        "--starts",
        "2",
        "--duration-s",
        "14",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("safety.md")).unwrap();
    assert!(md.contains("## swap (D = 0.15 m)"), "{md}");
    let r: SafetyReport = serde_json::from_str(&std::fs::read_to_string(out.join("safety.json")).unwrap()).unwrap();
    assert_eq!(r.scenarios.len(), 1);
    let l = &r.scenarios[0].per_l[0];
    assert_eq!((l.regions, l.runs, l.runs_below_d), (2, 2, 0));
    assert!(l.min_distance_m >= 0.15 && l.binding_rows > 0 && l.qp_solved > 0, "{l:?}");
    assert!(md.contains(&format!("| 2 | 2 | {:.4} | 0 | {} |", l.min_distance_m, l.qp_calls)), "{md}");
    let _ = std::fs::remove_dir_all(&out);
}
