//! Reduces run records to the paper's tables and figures: Table 3 (region areas) and the
//! means ± variance behind Figs 6 (φ^j), 7 (distances), 9 (ζ(t)) and 10 (travel), and the
//! confidence intervals over the starts.
//!
//! [`Aggregate`] computes them from a stream of records in two passes (the means, then the
//! deviations from them), keeping per (group, ℓ) only sums: one value per region, robot and
//! sample time, never a record. Every sum runs in the order the records come, from the same
//! starting value as `Iterator::sum`, so the results are bit-identical to summing the same
//! records held in memory in that order.

use crate::record::RunRecord;
use coverage_core::metrics::mean_var;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Mean and population variance over the starts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanVar {
    pub mean: f64,
    pub var: f64,
}

impl MeanVar {
    pub fn of(xs: &[f64]) -> MeanVar {
        let mut m = Moment::new();
        xs.iter().for_each(|&x| m.add(x));
        m.second_pass();
        xs.iter().for_each(|&x| m.add_deviation_sq(x));
        m.mean_var()
    }
}

/// The value `Iterator::<f64>::sum` starts from (so that a running sum equals it bit for bit).
fn sum_start() -> f64 {
    std::iter::empty::<f64>().sum()
}

/// A mean and a sum of squared deviations from it, over two passes: [`Moment::add`] every value,
/// [`Moment::second_pass`], then `add_deviation_*` every value again, in the same order.
#[derive(Clone, Copy, Debug)]
struct Moment {
    n: usize,
    sum: f64,
    mean: f64,
    dev: f64,
}

impl Moment {
    fn new() -> Moment {
        Moment { n: 0, sum: sum_start(), mean: f64::NAN, dev: sum_start() }
    }

    fn add(&mut self, x: f64) {
        self.n += 1;
        self.sum += x;
    }

    fn second_pass(&mut self) {
        self.mean = self.sum / self.n as f64;
    }

    /// (x − m)·(x − m), as [`mean_var`] computes it.
    fn add_deviation_sq(&mut self, x: f64) {
        self.dev += (x - self.mean) * (x - self.mean);
    }

    /// (x − m)², as [`MeanCi`] computes it.
    fn add_deviation_powi(&mut self, x: f64) {
        self.dev += (x - self.mean).powi(2);
    }

    /// [`mean_var`]'s mean and population variance (NaN without values).
    fn mean_var(&self) -> MeanVar {
        if self.n == 0 {
            let (mean, var) = mean_var(&[]);
            return MeanVar { mean, var };
        }
        MeanVar { mean: self.mean, var: self.dev / self.n as f64 }
    }

    /// The mean with its confidence interval (see [`MeanCi`]).
    fn mean_ci(&self) -> MeanCi {
        let n = self.n;
        let half_width = (n >= 2).then(|| {
            let s2 = self.dev / (n - 1) as f64;
            student_t_quantile(0.5 + CI_LEVEL / 2.0, (n - 1) as f64) * (s2 / n as f64).sqrt()
        });
        MeanCi { mean: if n == 0 { f64::NAN } else { self.sum / n as f64 }, half_width, n }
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

/// Summarises one scenario's records held in memory (ordered or not); `paper` is its Table 3
/// totals. The same as streaming them through an [`Aggregate`] of one group.
pub fn summarise_scenario(name: &str, records: &[RunRecord], paper: Option<&[f64]>) -> ScenarioSummary {
    let mut agg = Aggregate::new(vec![(name.to_string(), paper.map(<[f64]>::to_vec))]);
    let stats: Vec<RecordStats> = records.iter().map(RecordStats::from).collect();
    for pass in 0..2 {
        if pass == 1 {
            agg.second_pass();
        }
        for st in &stats {
            // In-memory records of one scenario: a mismatch between them is a programming error.
            agg.add(0, st).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
    agg.finish().unwrap_or_else(|e| panic!("{name}: {e}")).swap_remove(0).map_or_else(
        || ScenarioSummary { name: name.into(), paper_table3_totals: paper.map(|p| p.to_vec()), per_l: Vec::new() },
        |g| g.summary,
    )
}

/// The fields of a record that the summary and the confidence intervals read. Read from a record
/// line, the rest of the line (positions, per-region ζ, targets, hulls) is skipped, not decoded.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct RecordStats {
    pub regions: usize,
    pub duration_s: f64,
    pub region_list: Vec<RegionArea>,
    pub robots: Vec<RobotDistances>,
    pub efficiency_maco: f64,
    pub efficiency_optimum: Option<f64>,
    pub occupancy: Vec<f64>,
    pub samples: ZetaSamples,
    pub travel_m: Vec<f64>,
    /// JSON has no infinity: the +∞ of a run with one robot is written as `null`.
    #[serde(deserialize_with = "null_is_infinite")]
    pub min_distance_m: f64,
    pub qp: Vec<QpCounts>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct RegionArea {
    pub area_m2: f64,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct RobotDistances {
    pub centroid_distance_m: f64,
    pub deviation_m: f64,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct ZetaSamples {
    pub t_s: Vec<f64>,
    pub zeta: Vec<f64>,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct QpCounts {
    pub solves: u64,
    pub solved: u64,
    pub almost_solved: u64,
    pub fallbacks: u64,
    #[serde(default)]
    pub binding_rows_total: u64,
    #[serde(default)]
    pub max_iterations: u32,
}

fn null_is_infinite<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

impl From<&RunRecord> for RecordStats {
    fn from(r: &RunRecord) -> RecordStats {
        RecordStats {
            regions: r.regions,
            duration_s: r.duration_s,
            region_list: r.region_list.iter().map(|g| RegionArea { area_m2: g.area_m2 }).collect(),
            robots: r
                .robots
                .iter()
                .map(|b| RobotDistances { centroid_distance_m: b.centroid_distance_m, deviation_m: b.deviation_m })
                .collect(),
            efficiency_maco: r.efficiency_maco,
            efficiency_optimum: r.efficiency_optimum,
            occupancy: r.occupancy.clone(),
            samples: ZetaSamples { t_s: r.samples.t_s.clone(), zeta: r.samples.zeta.clone() },
            travel_m: r.travel_m.clone(),
            min_distance_m: r.min_distance_m,
            qp: r
                .qp
                .iter()
                .map(|q| QpCounts {
                    solves: q.solves,
                    solved: q.solved,
                    almost_solved: q.almost_solved,
                    fallbacks: q.fallbacks,
                    binding_rows_total: q.binding_rows_total,
                    max_iterations: q.max_iterations,
                })
                .collect(),
        }
    }
}

impl RecordStats {
    /// ζ over the second half of the run (t ≥ duration / 2).
    fn second_half(&self) -> Vec<f64> {
        let half = self.duration_s / 2.0;
        self.samples.t_s.iter().zip(&self.samples.zeta).filter(|(t, _)| **t >= half).map(|(_, z)| *z).collect()
    }
}

/// The running sums of one (group, ℓ).
struct LAcc {
    /// Records added in the first pass, and in the second.
    n: usize,
    n_second: usize,
    /// Of the group's first record of this ℓ: A(Q^j), robots, sample times.
    areas: Vec<f64>,
    robots: usize,
    t_s: Vec<f64>,
    /// Per sample time (over the shortest record): the sum of ζ; then its mean and the squared deviations.
    zeta_sum: Vec<f64>,
    zeta_mean: Vec<f64>,
    zeta_dev: Vec<f64>,
    occupancy: Vec<Moment>,
    centroid: Vec<Moment>,
    deviation: Vec<Moment>,
    travel: Vec<Moment>,
    steady: Moment,
    compared: usize,
    equal: usize,
    ratio_sum: f64,
    min_ratio: f64,
    min_distance: f64,
    qp_calls: u64,
    qp_solved: u64,
    qp_fallbacks: u64,
    /// The confidence intervals' per-run values: steady ζ, ζ at the end, mean travel, mean
    /// centroid distance, ε of M-ACO.
    ci: [Moment; 5],
}

impl LAcc {
    fn new(l: usize, first: &RecordStats) -> LAcc {
        let robots = first.robots.len();
        LAcc {
            n: 0,
            n_second: 0,
            areas: first.region_list.iter().map(|r| r.area_m2).collect(),
            robots,
            t_s: first.samples.t_s.clone(),
            zeta_sum: vec![sum_start(); first.samples.zeta.len()],
            zeta_mean: Vec::new(),
            zeta_dev: Vec::new(),
            occupancy: vec![Moment::new(); l],
            centroid: vec![Moment::new(); robots],
            deviation: vec![Moment::new(); robots],
            travel: vec![Moment::new(); robots],
            steady: Moment::new(),
            compared: 0,
            equal: 0,
            ratio_sum: sum_start(),
            min_ratio: f64::INFINITY,
            min_distance: f64::INFINITY,
            qp_calls: 0,
            qp_solved: 0,
            qp_fallbacks: 0,
            ci: [Moment::new(); 5],
        }
    }

    /// Whether `r` has what this ℓ's sums index, named if not.
    fn check(&self, r: &RecordStats) -> Result<(), AggregateError> {
        let (times, zetas) = (r.samples.t_s.len(), r.samples.zeta.len());
        if times != zetas {
            return Err(AggregateError::Samples { times, zetas });
        }
        let regions = self.occupancy.len();
        if r.occupancy.len() < regions {
            return Err(AggregateError::Occupancy { values: r.occupancy.len(), regions });
        }
        if r.robots.len() < self.robots || r.travel_m.len() < self.robots {
            return Err(AggregateError::Robots {
                robots: r.robots.len(),
                travel: r.travel_m.len(),
                regions,
                first_robots: self.robots,
            });
        }
        Ok(())
    }

    fn ci_values(r: &RecordStats, z: &[f64]) -> [f64; 5] {
        [
            mean_of(z),
            r.samples.zeta.last().copied().unwrap_or(f64::NAN),
            mean_of(&r.travel_m),
            mean_of(&r.robots.iter().map(|b| b.centroid_distance_m).collect::<Vec<_>>()),
            r.efficiency_maco,
        ]
    }

    fn add_first(&mut self, r: &RecordStats) -> Result<(), AggregateError> {
        self.check(r)?;
        self.n += 1;
        self.zeta_sum.truncate(r.samples.zeta.len());
        for (s, z) in self.zeta_sum.iter_mut().zip(&r.samples.zeta) {
            *s += z;
        }
        for (j, m) in self.occupancy.iter_mut().enumerate() {
            m.add(r.occupancy[j]);
        }
        for i in 0..self.robots {
            self.centroid[i].add(r.robots[i].centroid_distance_m);
            self.deviation[i].add(r.robots[i].deviation_m);
            self.travel[i].add(r.travel_m[i]);
        }
        let z = r.second_half();
        self.steady.add(mean_var(&z).0);
        if let Some(o) = r.efficiency_optimum {
            let m = r.efficiency_maco;
            let ratio = if o > 0.0 { m / o } else { 1.0 };
            self.compared += 1;
            self.equal += usize::from((m - o).abs() <= 1e-9 * o.abs().max(1e-12));
            self.ratio_sum += ratio;
            self.min_ratio = f64::min(self.min_ratio, ratio);
        }
        self.min_distance = f64::min(self.min_distance, r.min_distance_m);
        self.qp_calls += r.qp.iter().map(|q| q.solves).sum::<u64>();
        self.qp_solved += r.qp.iter().map(|q| q.solved + q.almost_solved).sum::<u64>();
        self.qp_fallbacks += r.qp.iter().map(|q| q.fallbacks).sum::<u64>();
        for (m, x) in self.ci.iter_mut().zip(Self::ci_values(r, &z)) {
            m.add(x);
        }
        Ok(())
    }

    fn second_pass(&mut self) {
        let n = self.n as f64;
        self.zeta_mean = self.zeta_sum.iter().map(|s| s / n).collect();
        self.zeta_dev = vec![sum_start(); self.zeta_sum.len()];
        let all =
            self.occupancy.iter_mut().chain(&mut self.centroid).chain(&mut self.deviation).chain(&mut self.travel);
        all.chain(std::iter::once(&mut self.steady)).chain(&mut self.ci).for_each(Moment::second_pass);
    }

    fn add_second(&mut self, r: &RecordStats) -> Result<(), AggregateError> {
        self.check(r)?;
        self.n_second += 1;
        for ((d, m), z) in self.zeta_dev.iter_mut().zip(&self.zeta_mean).zip(&r.samples.zeta) {
            *d += (z - m) * (z - m);
        }
        for (j, m) in self.occupancy.iter_mut().enumerate() {
            m.add_deviation_sq(r.occupancy[j]);
        }
        for i in 0..self.robots {
            self.centroid[i].add_deviation_sq(r.robots[i].centroid_distance_m);
            self.deviation[i].add_deviation_sq(r.robots[i].deviation_m);
            self.travel[i].add_deviation_sq(r.travel_m[i]);
        }
        let z = r.second_half();
        self.steady.add_deviation_sq(mean_var(&z).0);
        for (m, x) in self.ci.iter_mut().zip(Self::ci_values(r, &z)) {
            m.add_deviation_powi(x);
        }
        Ok(())
    }

    fn finish(self, l: usize) -> (LSummary, LConfidence) {
        let n = self.n as f64;
        let samples = self.zeta_sum.len();
        let optimum_gap = (self.compared > 0).then(|| OptimumGap {
            equal: self.equal,
            compared: self.compared,
            mean_ratio: self.ratio_sum / self.compared as f64,
            min_ratio: self.min_ratio,
        });
        let per = |v: &[Moment]| v.iter().map(Moment::mean_var).collect::<Vec<_>>();
        let summary = LSummary {
            regions: l,
            starts: self.n,
            total_area_m2: self.areas.iter().sum(),
            areas_m2: self.areas,
            occupancy: per(&self.occupancy),
            centroid_distance_m: per(&self.centroid),
            deviation_m: per(&self.deviation),
            travel_m: per(&self.travel),
            zeta_t_s: self.t_s[..samples].to_vec(),
            zeta_var: self.zeta_dev.iter().map(|d| d / n).collect(),
            zeta_mean: self.zeta_mean,
            zeta_steady: self.steady.mean_var(),
            optimum_gap,
            min_distance_m: self.min_distance,
            qp_calls: self.qp_calls,
            qp_solved: self.qp_solved,
            qp_fallbacks: self.qp_fallbacks,
        };
        let [zeta_steady, zeta_end, mean_travel_m, mean_centroid_distance_m, efficiency_maco] =
            self.ci.map(|m| m.mean_ci());
        let confidence = LConfidence {
            regions: l,
            starts: self.n,
            zeta_steady,
            zeta_end,
            mean_travel_m,
            mean_centroid_distance_m,
            efficiency_maco,
        };
        (summary, confidence)
    }
}

/// A record that does not fit its group of an [`Aggregate`], or passes that disagree.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AggregateError {
    #[error("samples.t_s has {times} values but samples.zeta {zetas}")]
    Samples { times: usize, zetas: usize },
    #[error("occupancy has {values} values for ℓ = {regions}")]
    Occupancy { values: usize, regions: usize },
    /// Fewer robots or travel distances than the group's first record with ℓ = `regions`.
    #[error("{robots} robots and {travel} travel distances, where the first record of ℓ = {regions} has {first_robots} robots")]
    Robots { robots: usize, travel: usize, regions: usize, first_robots: usize },
    #[error("ℓ = {regions} appears only in the second reading")]
    OnlyInSecondReading { regions: usize },
    #[error("{group} ℓ = {regions}: {first} records in the first reading but {second} in the second (did the files change?)")]
    PassesDiffer { group: String, regions: usize, first: usize, second: usize },
}

/// One group's results: its summary and confidence intervals (both under the group's name).
pub struct GroupResult {
    pub records: usize,
    pub summary: ScenarioSummary,
    pub confidence: ScenarioConfidence,
}

/// The summary and confidence intervals of named groups of records (scenarios, or scenarios at
/// one sweep point), from the records streamed twice in the same order: every record through
/// [`Aggregate::add`], then [`Aggregate::second_pass`], then every record again.
/// A group's name, its Table 3 totals of the paper (if any) and its accumulators per ℓ.
type Group = (String, Option<Vec<f64>>, BTreeMap<usize, LAcc>);

pub struct Aggregate {
    groups: Vec<Group>,
    second: bool,
}

impl Aggregate {
    /// Groups by name, each with its Table 3 totals of the paper (if any).
    pub fn new(groups: Vec<(String, Option<Vec<f64>>)>) -> Aggregate {
        Aggregate { groups: groups.into_iter().map(|(n, p)| (n, p, BTreeMap::new())).collect(), second: false }
    }

    /// Whether the first pass has no record of group `g` with ℓ = `l` yet.
    pub fn is_new(&self, g: usize, l: usize) -> bool {
        !self.second && !self.groups[g].2.contains_key(&l)
    }

    /// Adds a record of group `g` in the current pass; an error names what in the record does
    /// not fit its group (its samples, or fewer regions or robots than the group's first record).
    pub fn add(&mut self, g: usize, r: &RecordStats) -> Result<(), AggregateError> {
        let l = r.regions;
        let per_l = &mut self.groups[g].2;
        if self.second {
            per_l.get_mut(&l).ok_or(AggregateError::OnlyInSecondReading { regions: l })?.add_second(r)
        } else {
            per_l.entry(l).or_insert_with(|| LAcc::new(l, r)).add_first(r)
        }
    }

    /// Ends the first pass (the means are known from here on).
    pub fn second_pass(&mut self) {
        self.second = true;
        self.groups.iter_mut().flat_map(|g| g.2.values_mut()).for_each(LAcc::second_pass);
    }

    /// The results per group, in the order given to [`Aggregate::new`] (`None`: no records); an
    /// error if the passes saw different numbers of records.
    pub fn finish(self) -> Result<Vec<Option<GroupResult>>, AggregateError> {
        self.groups
            .into_iter()
            .map(|(name, paper, per_l)| {
                if per_l.is_empty() {
                    return Ok(None);
                }
                let records = per_l.values().map(|a| a.n).sum();
                let mut ls = Vec::new();
                let mut cis = Vec::new();
                for (l, a) in per_l {
                    if a.n_second != a.n {
                        return Err(AggregateError::PassesDiffer {
                            group: name,
                            regions: l,
                            first: a.n,
                            second: a.n_second,
                        });
                    }
                    let (s, c) = a.finish(l);
                    ls.push(s);
                    cis.push(c);
                }
                Ok(Some(GroupResult {
                    records,
                    summary: ScenarioSummary { name: name.clone(), paper_table3_totals: paper, per_l: ls },
                    confidence: ScenarioConfidence { name, per_l: cis },
                }))
            })
            .collect()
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
        let _ = writeln!(o, "{}\n", crate::raster_bias::summary_note());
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

/// Confidence level of [`MeanCi`].
pub const CI_LEVEL: f64 = 0.95;

/// A mean over the starts with the half-width of its 95 % confidence interval (Student t with
/// n − 1 degrees of freedom and the sample standard deviation); no interval below 2 starts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanCi {
    pub mean: f64,
    pub half_width: Option<f64>,
    pub n: usize,
}

impl MeanCi {
    pub fn of(xs: &[f64]) -> MeanCi {
        let mut m = Moment::new();
        xs.iter().for_each(|&x| m.add(x));
        m.second_pass();
        xs.iter().for_each(|&x| m.add_deviation_powi(x));
        m.mean_ci()
    }
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, 9 terms; relative error below 1e-13).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection.
        return (std::f64::consts::PI / (std::f64::consts::PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let s: f64 = C[0] + C.iter().enumerate().skip(1).map(|(i, c)| c / (x + i as f64)).sum::<f64>();
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

/// The continued fraction of the incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    let tiny = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < tiny {
        d = tiny;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=300 {
        let m = m as f64;
        let m2 = 2.0 * m;
        for aa in [m * (b - m) * x / ((qam + m2) * (a + m2)), -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))] {
            d = 1.0 + aa * d;
            if d.abs() < tiny {
                d = tiny;
            }
            c = 1.0 + aa / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            h *= d * c;
        }
        if (d * c - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// The regularised incomplete beta function I_x(a, b).
fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let front = (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(a, b, x) / a
    } else {
        1.0 - front * beta_cf(b, a, 1.0 - x) / b
    }
}

/// The `p` quantile (p > 0.5) of Student's t with `df` degrees of freedom, by bisection on its CDF.
pub fn student_t_quantile(p: f64, df: f64) -> f64 {
    // P(T > t) = I_{df/(df+t²)}(df/2, 1/2) / 2.
    let upper = |t: f64| 0.5 * inc_beta(df / 2.0, 0.5, df / (df + t * t));
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while upper(hi) > 1.0 - p && hi < 1e12 {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if upper(mid) > 1.0 - p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Confidence intervals of one ℓ of one scenario, over its starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LConfidence {
    pub regions: usize,
    pub starts: usize,
    /// Mean ζ over the second half of a run.
    pub zeta_steady: MeanCi,
    /// ζ at the end of a run.
    pub zeta_end: MeanCi,
    /// Travel distance averaged over the robots of a run, m.
    pub mean_travel_m: MeanCi,
    /// ‖p_ib − c^j‖ averaged over the robots of a run, m.
    pub mean_centroid_distance_m: MeanCi,
    /// ε of M-ACO's allocation.
    pub efficiency_maco: MeanCi,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioConfidence {
    pub name: String,
    pub per_l: Vec<LConfidence>,
}

/// The confidence intervals of an experiment (`confidence.json`, `confidence.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Confidence {
    pub level: f64,
    pub scenarios: Vec<ScenarioConfidence>,
}

fn mean_of(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Confidence intervals per (named group of records held in memory, ℓ); groups are scenarios
/// or, in a sweep, scenarios at one sweep point. The same as streaming them through an
/// [`Aggregate`].
pub fn confidence(groups: &[(String, &[RunRecord])]) -> Confidence {
    let mut agg = Aggregate::new(groups.iter().map(|(name, _)| (name.clone(), None)).collect());
    let stats: Vec<Vec<RecordStats>> =
        groups.iter().map(|(_, records)| records.iter().map(RecordStats::from).collect()).collect();
    for pass in 0..2 {
        if pass == 1 {
            agg.second_pass();
        }
        for (g, st) in stats.iter().enumerate() {
            for r in st {
                agg.add(g, r).unwrap_or_else(|e| panic!("{}: {e}", groups[g].0));
            }
        }
    }
    let results = agg.finish().unwrap_or_else(|e| panic!("{e}"));
    let scenarios = results
        .into_iter()
        .zip(groups)
        .map(|(g, (name, _))| g.map_or(ScenarioConfidence { name: name.clone(), per_l: Vec::new() }, |g| g.confidence))
        .collect();
    Confidence { level: CI_LEVEL, scenarios }
}

fn ci(m: &MeanCi, digits: usize) -> String {
    match m.half_width {
        Some(h) => format!("{:.*} ± {:.*}", digits, m.mean, digits, h),
        None => format!("{:.*} (no interval: 1 start)", digits, m.mean),
    }
}

/// The confidence intervals as a Markdown table per group.
pub fn confidence_markdown(c: &Confidence) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "# Confidence intervals\n\nMean ± half-width of the {:.0} % confidence interval over the starts (Student t, \
         n − 1 degrees of freedom). Per-run values: steady ζ is the mean over the second half of the run; travel and \
         centroid distance are averaged over the robots.\n",
        c.level * 100.0
    );
    for sc in &c.scenarios {
        let _ = writeln!(o, "## {}\n", sc.name);
        let _ = writeln!(o, "| ℓ | starts | steady ζ | ζ at end | mean travel (m) | mean ‖p_ib − c^j‖ (m) | ε M-ACO |");
        let _ = writeln!(o, "|---|---|---|---|---|---|---|");
        for l in &sc.per_l {
            let _ = writeln!(
                o,
                "| {} | {} | {} | {} | {} | {} | {} |",
                l.regions,
                l.starts,
                ci(&l.zeta_steady, 4),
                ci(&l.zeta_end, 4),
                ci(&l.mean_travel_m, 2),
                ci(&l.mean_centroid_distance_m, 3),
                ci(&l.efficiency_maco, 4)
            );
        }
        let _ = writeln!(o);
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn student_t_quantiles_match_tables() {
        // 97.5 % quantiles, computed independently with mpmath (betainc + findroot, 30 digits).
        let table = [
            (1.0, 12.706204736174705),
            (2.0, 4.302652729749464),
            (3.0, 3.1824463052837095),
            (5.0, 2.5705818356363155),
            (10.0, 2.228138851986275),
            (30.0, 2.042272456301238),
            (49.0, 2.0095752371292397),
            (1000.0, 1.9623390808264085),
        ];
        for (df, want) in table {
            let got = student_t_quantile(0.975, df);
            assert!((got - want).abs() < 1e-9 * want, "df {df}: {got} vs {want}");
        }
        // df = 1 is the Cauchy distribution: the quantile is tan(π (p − ½)).
        let p: f64 = 0.9;
        assert!((student_t_quantile(p, 1.0) - (std::f64::consts::PI * (p - 0.5)).tan()).abs() < 1e-9);
    }

    #[test]
    fn mean_ci_uses_sample_deviation_and_needs_two_values() {
        // [1, 2, 3]: mean 2, sample standard deviation 1, so half-width t(0.975, 2) / √3.
        let m = MeanCi::of(&[1.0, 2.0, 3.0]);
        assert_eq!(m.n, 3);
        assert!((m.mean - 2.0).abs() < 1e-15);
        let want = 4.302652729749464 / 3f64.sqrt();
        assert!((m.half_width.unwrap() - want).abs() < 1e-9, "{m:?}");
        let one = MeanCi::of(&[5.0]);
        assert_eq!((one.mean, one.half_width), (5.0, None));
        assert!(ci(&one, 2).contains("no interval"));
    }
}
