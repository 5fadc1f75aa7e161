//! The safety filter's report over an experiment's records: per scenario and ℓ, the smallest
//! robot–robot distance of any step of any run against D, and what the CBF-QP did to keep it
//! (binding barrier rows, Clarabel solves, fallbacks). Written as `safety.json` and `safety.md`
//! beside the summary.

use crate::summary::RecordStats;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SafetyReport {
    pub scenarios: Vec<ScenarioSafety>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioSafety {
    pub name: String,
    /// D, the collision distance the runs were made with (m).
    pub collision_distance_m: f64,
    pub per_l: Vec<LSafety>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LSafety {
    pub regions: usize,
    pub runs: usize,
    /// The smallest distance between two robots at any step of any run (m).
    pub min_distance_m: f64,
    /// Runs with some step where two robots were closer than D.
    pub runs_below_d: usize,
    /// CBF-QP calls (one per robot and step), calls Clarabel solved (a barrier bound the clamped
    /// nominal), barrier rows active at the solutions summed over the calls, fallbacks to the
    /// safe command, the most Clarabel iterations of one call.
    pub qp_calls: u64,
    pub qp_solved: u64,
    pub binding_rows: u64,
    pub fallbacks: u64,
    pub max_iterations: u32,
}

impl LSafety {
    fn new(regions: usize) -> LSafety {
        LSafety {
            regions,
            runs: 0,
            min_distance_m: f64::INFINITY,
            runs_below_d: 0,
            qp_calls: 0,
            qp_solved: 0,
            binding_rows: 0,
            fallbacks: 0,
            max_iterations: 0,
        }
    }

    fn add(&mut self, r: &RecordStats, d: f64) {
        self.runs += 1;
        self.min_distance_m = self.min_distance_m.min(r.min_distance_m);
        self.runs_below_d += usize::from(r.min_distance_m < d);
        for q in &r.qp {
            self.qp_calls += q.solves;
            self.qp_solved += q.solved;
            self.binding_rows += q.binding_rows_total;
            self.fallbacks += q.fallbacks;
            self.max_iterations = self.max_iterations.max(q.max_iterations);
        }
    }
}

/// The counts of one named record group (a scenario, or a scenario at one sweep point) as its
/// records stream by: memory per ℓ, not per record.
#[derive(Clone, Debug)]
pub struct SafetyAcc {
    collision_distance_m: f64,
    per_l: BTreeMap<usize, LSafety>,
}

impl SafetyAcc {
    /// A group whose runs used collision distance D = `collision_distance_m`.
    pub fn new(collision_distance_m: f64) -> SafetyAcc {
        SafetyAcc { collision_distance_m, per_l: BTreeMap::new() }
    }

    pub fn add(&mut self, r: &RecordStats) {
        let d = self.collision_distance_m;
        self.per_l.entry(r.regions).or_insert_with(|| LSafety::new(r.regions)).add(r, d);
    }

    /// The group's section of the report, ℓ ascending.
    pub fn named(&self, name: &str) -> ScenarioSafety {
        ScenarioSafety {
            name: name.to_string(),
            collision_distance_m: self.collision_distance_m,
            per_l: self.per_l.values().cloned().collect(),
        }
    }
}

/// The report as Markdown tables.
pub fn to_markdown(r: &SafetyReport) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "# Safety filter\n\nThe smallest robot–robot distance at any step of any run against D, and what the \
         CBF-QP did: calls (one per robot and step), calls Clarabel solved (a barrier row bound the clamped \
         nominal command), barrier rows active at those solutions, fallbacks to the safe command, the most \
         solver iterations of one call.\n"
    );
    for sc in &r.scenarios {
        let _ = writeln!(o, "## {} (D = {} m)\n", sc.name, sc.collision_distance_m);
        let _ = writeln!(
            o,
            "| ℓ | runs | min distance (m) | runs below D | QP calls | Clarabel solves | binding rows | fallbacks | most iterations |"
        );
        let _ = writeln!(o, "|---|---|---|---|---|---|---|---|---|");
        for l in &sc.per_l {
            let _ = writeln!(
                o,
                "| {} | {} | {:.4} | {} | {} | {} | {} | {} | {} |",
                l.regions,
                l.runs,
                l.min_distance_m,
                l.runs_below_d,
                l.qp_calls,
                l.qp_solved,
                l.binding_rows,
                l.fallbacks,
                l.max_iterations
            );
        }
        let _ = writeln!(o);
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use coverage_core::cbf::CbfStats;

    fn record(l: usize, min_d: f64, binding: u64, fallbacks: u64) -> RecordStats {
        let q = CbfStats {
            solves: 10,
            clamped: 6,
            solved: 4 - fallbacks.min(4),
            fallbacks,
            binding_rows_total: binding,
            max_iterations: 7 + binding as u32,
            ..CbfStats::default()
        };
        let r = coverage_core::record::RunRecord {
            scenario: "s".into(),
            regions: l,
            start: 0,
            sweep: Default::default(),
            seeds: coverage_core::record::Seeds { targets: 0, kmeans: 0, maco: 0, bases: 0 },
            dt_s: 0.02,
            duration_s: 1.0,
            targets: vec![],
            region_list: vec![],
            robots: vec![],
            efficiency_maco: 1.0,
            efficiency_optimum: None,
            occupancy: vec![],
            samples: Default::default(),
            travel_m: vec![],
            min_distance_m: min_d,
            qp: vec![q.clone(), q],
            engine: "headless".into(),
            wall_time_s: 0.0,
        };
        RecordStats::from(&r)
    }

    #[test]
    fn counts_per_l_and_runs_below_d() {
        let rs = [record(2, 0.16, 3, 0), record(2, 0.149, 1, 1), record(3, 0.4, 0, 0)];
        let mut acc = SafetyAcc::new(0.15);
        for x in &rs {
            acc.add(x);
        }
        let r = SafetyReport { scenarios: vec![acc.named("swap")] };
        let sc = &r.scenarios[0];
        assert_eq!(sc.per_l.len(), 2);
        let l2 = &sc.per_l[0];
        assert_eq!((l2.regions, l2.runs, l2.runs_below_d), (2, 2, 1));
        assert_eq!(l2.min_distance_m, 0.149);
        assert_eq!((l2.qp_calls, l2.binding_rows, l2.fallbacks, l2.max_iterations), (40, 8, 2, 10));
        assert_eq!(l2.qp_solved, 4 + 4 + 3 + 3);
        assert_eq!((sc.per_l[1].runs_below_d, sc.per_l[1].binding_rows), (0, 0));
        let md = to_markdown(&r);
        assert!(md.contains("## swap (D = 0.15 m)"), "{md}");
        assert!(md.contains("| 2 | 2 | 0.1490 | 1 | 40 | 14 | 8 | 2 | 10 |"), "{md}");
    }
}
