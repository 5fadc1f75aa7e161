//! Reduces run records to the paper's tables and figures: Table 3 (region areas) and the
//! means ± variance behind Figs 6 (φ^j), 7 (distances), 9 (ζ(t)) and 10 (travel).

use crate::record::RunRecord;
use coverage_core::metrics::mean_var;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// Mean and population variance over the starts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanVar {
    pub mean: f64,
    pub var: f64,
}

impl MeanVar {
    pub fn of(xs: &[f64]) -> MeanVar {
        let (mean, var) = mean_var(xs);
        MeanVar { mean, var }
    }
}

/// The paper's Table 3 totals, for comparison in the summary.
pub use coverage_core::targets::{PAPER_TABLE3_CLUSTERED, PAPER_TABLE3_UNIFORM};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub runs: usize,
    pub scenarios: Vec<ScenarioSummary>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioSummary {
    pub name: String,
    /// The paper's Table 3 totals for this kind of target set, if it has one.
    pub paper_table3_totals: Option<Vec<f64>>,
    pub per_l: Vec<LSummary>,
}

/// M-ACO's ε against the exhaustive optimum over the starts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OptimumGap {
    /// Starts where M-ACO found the optimum (|Δε| ≤ 1e-9·ε*).
    pub equal: usize,
    pub compared: usize,
    /// Mean and worst ε_MACO / ε*.
    pub mean_ratio: f64,
    pub min_ratio: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LSummary {
    pub regions: usize,
    pub starts: usize,
    /// Table 3: A(Q^j) per region (identical over starts: K-means has a fixed seed).
    pub areas_m2: Vec<f64>,
    pub total_area_m2: f64,
    /// Fig. 6: φ^j per region.
    pub occupancy: Vec<MeanVar>,
    /// Fig. 7: ‖p_ib − c^j‖ per robot, and its deviation from the nearest centroid.
    pub centroid_distance_m: Vec<MeanVar>,
    pub deviation_m: Vec<MeanVar>,
    /// Fig. 10: final travel distance per robot.
    pub travel_m: Vec<MeanVar>,
    /// Fig. 9: ζ(t), mean and variance over the starts at each sample time.
    pub zeta_t_s: Vec<f64>,
    pub zeta_mean: Vec<f64>,
    pub zeta_var: Vec<f64>,
    /// Mean of ζ over the second half of each run ("steady value"), over the starts.
    pub zeta_steady: MeanVar,
    pub optimum_gap: Option<OptimumGap>,
    /// Smallest robot–robot distance in any run.
    pub min_distance_m: f64,
    /// Filter calls, Clarabel solves (a barrier bound), fallbacks to the safe command.
    pub qp_calls: u64,
    pub qp_solved: u64,
    pub qp_fallbacks: u64,
}

/// Summarises one scenario's records (ordered or not); `paper` is its Table 3 totals.
pub fn summarise_scenario(name: &str, records: &[RunRecord], paper: Option<&[f64]>) -> ScenarioSummary {
    let mut ls: Vec<usize> = records.iter().map(|r| r.regions).collect();
    ls.sort_unstable();
    ls.dedup();
    let per_l = ls
        .iter()
        .map(|&l| {
            let rs: Vec<&RunRecord> = records.iter().filter(|r| r.regions == l).collect();
            summarise_l(l, &rs)
        })
        .collect();
    ScenarioSummary { name: name.into(), paper_table3_totals: paper.map(|p| p.to_vec()), per_l }
}

fn per_index(rs: &[&RunRecord], n: usize, f: impl Fn(&RunRecord, usize) -> f64) -> Vec<MeanVar> {
    (0..n).map(|i| MeanVar::of(&rs.iter().map(|r| f(r, i)).collect::<Vec<_>>())).collect()
}

fn summarise_l(l: usize, rs: &[&RunRecord]) -> LSummary {
    let first = rs[0];
    let areas: Vec<f64> = first.region_list.iter().map(|r| r.area_m2).collect();
    let n = first.robots.len();
    let samples = rs.iter().map(|r| r.samples.zeta.len()).min().unwrap_or(0);
    let mut zeta_mean = Vec::with_capacity(samples);
    let mut zeta_var = Vec::with_capacity(samples);
    for k in 0..samples {
        let mv = MeanVar::of(&rs.iter().map(|r| r.samples.zeta[k]).collect::<Vec<_>>());
        zeta_mean.push(mv.mean);
        zeta_var.push(mv.var);
    }
    let steady: Vec<f64> = rs
        .iter()
        .map(|r| {
            let half = r.duration_s / 2.0;
            let z: Vec<f64> =
                r.samples.t_s.iter().zip(&r.samples.zeta).filter(|(t, _)| **t >= half).map(|(_, z)| *z).collect();
            mean_var(&z).0
        })
        .collect();
    let compared: Vec<(f64, f64)> =
        rs.iter().filter_map(|r| r.efficiency_optimum.map(|o| (r.efficiency_maco, o))).collect();
    let optimum_gap = (!compared.is_empty()).then(|| {
        let ratios: Vec<f64> = compared.iter().map(|(m, o)| if *o > 0.0 { m / o } else { 1.0 }).collect();
        OptimumGap {
            equal: compared.iter().filter(|(m, o)| (m - o).abs() <= 1e-9 * o.abs().max(1e-12)).count(),
            compared: compared.len(),
            mean_ratio: mean_var(&ratios).0,
            min_ratio: ratios.iter().copied().fold(f64::INFINITY, f64::min),
        }
    });
    LSummary {
        regions: l,
        starts: rs.len(),
        total_area_m2: areas.iter().sum(),
        areas_m2: areas,
        occupancy: per_index(rs, l, |r, j| r.occupancy[j]),
        centroid_distance_m: per_index(rs, n, |r, i| r.robots[i].centroid_distance_m),
        deviation_m: per_index(rs, n, |r, i| r.robots[i].deviation_m),
        travel_m: per_index(rs, n, |r, i| r.travel_m[i]),
        zeta_t_s: first.samples.t_s[..samples].to_vec(),
        zeta_mean,
        zeta_var,
        zeta_steady: MeanVar::of(&steady),
        optimum_gap,
        min_distance_m: rs.iter().map(|r| r.min_distance_m).fold(f64::INFINITY, f64::min),
        qp_calls: rs.iter().flat_map(|r| r.qp.iter()).map(|q| q.solves).sum(),
        qp_solved: rs.iter().flat_map(|r| r.qp.iter()).map(|q| q.solved + q.almost_solved).sum(),
        qp_fallbacks: rs.iter().flat_map(|r| r.qp.iter()).map(|q| q.fallbacks).sum(),
    }
}

fn mv(m: &MeanVar) -> String {
    format!("{:.3} ± {:.3}", m.mean, m.var)
}

/// The summary as Markdown tables (written beside summary.json).
pub fn to_markdown(s: &Summary) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "# Experiment summary\n\n{} runs. Values are mean ± variance over the starts.\n", s.runs);
    for sc in &s.scenarios {
        let _ = writeln!(o, "## {}\n", sc.name);
        let _ = writeln!(o, "### Table 3: region areas (m²)\n");
        let _ = writeln!(o, "| ℓ | areas A(Q^j) | total | paper total |\n|---|---|---|---|");
        for l in &sc.per_l {
            let areas: Vec<String> = l.areas_m2.iter().map(|a| format!("{a:.1}")).collect();
            let paper = sc
                .paper_table3_totals
                .as_ref()
                .and_then(|p| p.get(l.regions - 1))
                .map_or("–".to_string(), |v| format!("{v:.1}"));
            let _ = writeln!(o, "| {} | {} | {:.1} | {} |", l.regions, areas.join(", "), l.total_area_m2, paper);
        }
        let _ = writeln!(o, "\n### Fig. 6: occupancy ratio φ^j per region\n\n| ℓ | φ^j |\n|---|---|");
        for l in &sc.per_l {
            let v: Vec<String> = l.occupancy.iter().map(mv).collect();
            let _ = writeln!(o, "| {} | {} |", l.regions, v.join("; "));
        }
        let _ = writeln!(
            o,
            "\n### Fig. 7: distance to the allocated centroid / deviation from the nearest (m), per robot\n"
        );
        let _ = writeln!(o, "| ℓ | ‖p_ib − c^j‖ | deviation |\n|---|---|---|");
        for l in &sc.per_l {
            let d: Vec<String> = l.centroid_distance_m.iter().map(mv).collect();
            let e: Vec<String> = l.deviation_m.iter().map(mv).collect();
            let _ = writeln!(o, "| {} | {} | {} |", l.regions, d.join("; "), e.join("; "));
        }
        let _ = writeln!(o, "\n### Fig. 9 and 10: coverage ratio and travel\n");
        let _ = writeln!(
            o,
            "| ℓ | steady ζ (2nd half) | ζ at end | travel per robot (m) | mean travel (m) | min distance (m) | QP calls / Clarabel solves / fallbacks | M-ACO = optimum | ε/ε* mean (min) |"
        );
        let _ = writeln!(o, "|---|---|---|---|---|---|---|---|---|");
        for l in &sc.per_l {
            let t: Vec<String> = l.travel_m.iter().map(|m| format!("{:.1}", m.mean)).collect();
            let mean_travel = l.travel_m.iter().map(|m| m.mean).sum::<f64>() / l.travel_m.len().max(1) as f64;
            let end = l.zeta_mean.last().copied().unwrap_or(f64::NAN);
            let (eq, ratio) = match &l.optimum_gap {
                Some(g) => (format!("{}/{}", g.equal, g.compared), format!("{:.4} ({:.4})", g.mean_ratio, g.min_ratio)),
                None => ("–".into(), "–".into()),
            };
            let _ = writeln!(
                o,
                "| {} | {} | {:.3} | {} | {:.1} | {:.4} | {} / {} / {} | {} | {} |",
                l.regions,
                mv(&l.zeta_steady),
                end,
                t.join(", "),
                mean_travel,
                l.min_distance_m,
                l.qp_calls,
                l.qp_solved,
                l.qp_fallbacks,
                eq,
                ratio
            );
        }
        let _ = writeln!(o);
    }
    o
}
