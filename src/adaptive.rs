//! `swarm adaptive`: the adaptive layer-1 experiments, headless — robots lost (and returned)
//! during a run, ζ(t) with and without online re-allocation, mean over the starts; CSV, a
//! Markdown summary and one figure per experiment.

use crate::figures::{colour, ensure_font, font, footer, footer_h, header, header_h};
use anyhow::{Context, Result};
use coverage_core::adaptive::{
    normalise_targets, run_adaptive, run_adaptive_holes, AdaptiveRun, EventKind, HolesChange, RobotEvent,
};
use coverage_core::config::Config;
use coverage_core::experiment::{layer1_plan, prepare, PreparedScenario};
use coverage_core::layer1::Layer1Plan;
use coverage_core::par::{stream, Order};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One experiment: its name, what it shows, and the events of a start.
pub struct AdaptiveExperiment {
    pub name: &'static str,
    pub title: &'static str,
    pub events: fn(&Layer1Plan) -> Vec<RobotEvent>,
}

/// The robot whose loss hurts most by the plan: the lowest id among the robots of the regions
/// with the fewest robots, of the robots not in `except`.
pub fn weakest_robot(plan: &Layer1Plan, except: &[usize]) -> usize {
    let team = |j: usize| plan.robots_of(j).iter().filter(|i| !except.contains(i)).count();
    (0..plan.robots()).filter(|i| !except.contains(i)).min_by_key(|&i| (team(plan.region_of_robot[i]), i)).unwrap_or(0)
}

fn one_lost(plan: &Layer1Plan) -> Vec<RobotEvent> {
    vec![RobotEvent { t_s: 40.0, robot: weakest_robot(plan, &[]), kind: EventKind::Lost }]
}

fn two_lost_one_back(plan: &Layer1Plan) -> Vec<RobotEvent> {
    let a = weakest_robot(plan, &[]);
    let b = weakest_robot(plan, &[a]);
    vec![
        RobotEvent { t_s: 40.0, robot: a, kind: EventKind::Lost },
        RobotEvent { t_s: 40.0, robot: b, kind: EventKind::Lost },
        RobotEvent { t_s: 80.0, robot: a, kind: EventKind::Returned },
    ]
}

pub const EXPERIMENTS: [AdaptiveExperiment; 2] = [
    AdaptiveExperiment { name: "loss", title: "one robot lost at t = 40 s", events: one_lost },
    AdaptiveExperiment {
        name: "loss-return",
        title: "two robots lost at t = 40 s, one back at t = 80 s",
        events: two_lost_one_back,
    },
];

/// Mean ζ(t) over the starts of one variant.
#[derive(Clone, Debug)]
pub struct MeanCurve {
    pub t_s: Vec<f64>,
    pub zeta: Vec<f64>,
}

/// What the summaries, curves and figures need of one variant's runs, summed as the runs come
/// (in start order, so every mean equals the mean over the runs held in memory, bit for bit):
/// ζ(t) summed per sample time over the shortest run, re-allocations, and per robot the battery
/// figures. No run is kept.
#[derive(Clone, Debug, Default)]
pub struct Variant {
    /// Runs added.
    pub runs: usize,
    /// The first run's sample times and last sample time.
    t_s: Vec<f64>,
    pub t_end_s: Option<f64>,
    zeta_sum: Vec<f64>,
    /// Re-allocations over all runs.
    pub plans: usize,
    /// Per robot (of the first run): Σ charging, Σ away, Σ flights home, least energy, least at
    /// a landing, largest delay home.
    battery: Vec<(f64, f64, f64, f64, f64, f64)>,
    /// Least energy of any robot in any run (J).
    pub least_energy_j: f64,
}

impl Variant {
    pub fn new() -> Variant {
        Variant { least_energy_j: f64::INFINITY, ..Variant::default() }
    }

    /// Adds the next run (in start order).
    pub fn add(&mut self, r: &AdaptiveRun) {
        let zero = std::iter::empty::<f64>().sum::<f64>();
        if self.runs == 0 {
            self.t_s = r.t_s.clone();
            self.t_end_s = r.t_s.last().copied();
            self.zeta_sum = vec![zero; r.zeta.len()];
            self.battery =
                r.battery.iter().map(|_| (zero, zero, zero, f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY)).collect();
        }
        self.runs += 1;
        self.zeta_sum.truncate(r.zeta.len());
        for (s, z) in self.zeta_sum.iter_mut().zip(&r.zeta) {
            *s += z;
        }
        self.plans += r.plans.len();
        for (acc, b) in self.battery.iter_mut().zip(&r.battery) {
            acc.0 += b.charging_s;
            acc.1 += b.away_s;
            acc.2 += b.returns as f64;
            acc.3 = f64::min(acc.3, b.min_energy_j);
            acc.4 = f64::min(acc.4, b.min_landing_j);
            acc.5 = f64::max(acc.5, b.worst_delay_s);
        }
        self.least_energy_j = r.battery.iter().map(|b| b.min_energy_j).fold(self.least_energy_j, f64::min);
    }

    /// The mean ζ(t) over the runs (over the shortest run's samples).
    pub fn curve(&self) -> MeanCurve {
        let len = self.zeta_sum.len().min(self.t_s.len());
        let n = self.runs as f64;
        MeanCurve { t_s: self.t_s[..len].to_vec(), zeta: self.zeta_sum[..len].iter().map(|s| s / n).collect() }
    }

    /// Re-allocations per run.
    pub fn plans_per_run(&self) -> f64 {
        self.plans as f64 / self.runs.max(1) as f64
    }
}

/// Runs `jobs` on all cores and adds each run to `variants[v]` (`v` from the job) in job order,
/// holding only the runs in progress or waiting for an earlier one.
fn run_into<J: Sync>(jobs: &[J], variants: &mut [Variant], run: &(dyn Fn(&J) -> (usize, AdaptiveRun) + Sync)) {
    let threads = rayon::current_num_threads();
    let work = |j: &J| run(j);
    let sink = &mut |(v, r): (usize, AdaptiveRun)| {
        variants[v].add(&r);
        Ok::<(), std::convert::Infallible>(())
    };
    let Ok(()) = stream(jobs.iter(), threads, 2 * threads, Order::Items, &work, sink);
}

/// Mean of ζ over `t ∈ [a, b]`.
pub fn window_mean(c: &MeanCurve, a: f64, b: f64) -> f64 {
    let v: Vec<f64> =
        c.t_s.iter().zip(&c.zeta).filter(|(t, _)| **t >= a - 1e-9 && **t <= b + 1e-9).map(|(_, z)| *z).collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// One experiment's result: both variants over the starts.
pub struct ExperimentResult {
    pub name: &'static str,
    pub title: &'static str,
    pub static_runs: Variant,
    pub adaptive_runs: Variant,
}

/// Runs every experiment on `starts` starts of `scenario` with ℓ = `l` for `duration_s`.
pub fn run_experiments(
    config: &Config,
    scenario: &str,
    l: usize,
    starts: usize,
    duration_s: f64,
) -> Result<Vec<ExperimentResult>> {
    let mut cfg = config.clone();
    cfg.adaptive.reallocation.enabled = true;
    let sc: PreparedScenario = prepare(&cfg, scenario, &[l])?;
    let mut out = Vec::new();
    for ex in &EXPERIMENTS {
        let jobs: Vec<(usize, bool)> = (0..starts).flat_map(|s| [(s, false), (s, true)]).collect();
        let mut v = [Variant::new(), Variant::new()];
        run_into(&jobs, &mut v, &|&(s, re)| {
            let events = (ex.events)(&layer1_plan(&cfg, &sc, l, s));
            (usize::from(re), run_adaptive(&cfg, &sc, l, s, duration_s, &events, re))
        });
        let [static_runs, adaptive_runs] = v;
        out.push(ExperimentResult { name: ex.name, title: ex.title, static_runs, adaptive_runs });
    }
    Ok(out)
}

/// The Markdown summary of the results.
pub fn summary_markdown(results: &[ExperimentResult], scenario: &str, l: usize, config: &Config) -> String {
    let r = &config.adaptive.reallocation;
    let mut s = String::new();
    let _ = writeln!(s, "# Adaptive layer 1: robot loss and return\n");
    let _ = writeln!(
        s,
        "Scenario `{scenario}`, ℓ = {l}, {} starts each, headless. Lost after {} s of silence, back after {} s \
         of steady reports, at most one re-allocation per {} s. The lost robot is the lowest-id robot of the \
         regions with the fewest robots (its loss leaves one of the least-staffed regions short).\n",
        results.first().map_or(0, |x| x.static_runs.runs),
        r.lost_after_s,
        r.rejoin_after_s,
        r.min_interval_s
    );
    let _ = writeln!(s, "| experiment | variant | mean ζ, 0–40 s | mean ζ, 40–80 s | mean ζ, 80–120 s | ζ(end) | re-allocations per run |");
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for x in results {
        for (name, runs) in [("static (paper)", &x.static_runs), ("re-allocation", &x.adaptive_runs)] {
            let c = runs.curve();
            let end = c.t_s.last().copied().unwrap_or(0.0);
            let plans = runs.plans_per_run();
            let _ = writeln!(
                s,
                "| {} | {name} | {:.4} | {:.4} | {:.4} | {:.4} | {plans:.2} |",
                x.title,
                window_mean(&c, 0.0, 40.0),
                window_mean(&c, 40.0, 80.0),
                window_mean(&c, 80.0, end),
                c.zeta.last().copied().unwrap_or(f64::NAN),
            );
        }
    }
    s
}

/// `t, static, reallocation` rows of the mean ζ(t).
pub fn curves_csv(x: &ExperimentResult) -> String {
    let (a, b) = (x.static_runs.curve(), x.adaptive_runs.curve());
    let mut s = String::from("t_s,zeta_static,zeta_reallocation\n");
    for k in 0..a.t_s.len().min(b.t_s.len()) {
        let _ = writeln!(s, "{:.3},{:.6},{:.6}", a.t_s[k], a.zeta[k], b.zeta[k]);
    }
    s
}

/// The figure of one experiment: mean ζ(t) of both variants.
pub fn figure(path: &Path, x: &ExperimentResult, scenario: &str, l: usize) -> Result<()> {
    let legend = ["static allocation (the paper)", "online re-allocation"];
    let caption = format!(
        "Mean ζ(t) over {} starts of {scenario}, ℓ = {l}: {}. Lower is better covered.",
        x.static_runs.runs, x.title
    );
    let lines =
        [caption, "Dashed lines: the events (losses at 40 s; in the second experiment a return at 80 s).".into()];
    let mut events = vec![40.0];
    if x.name == "loss-return" {
        events.push(80.0);
    }
    figure_with(path, x, legend, &lines, &events)
}

/// A figure of mean ζ(t) of both variants with the given legend, caption lines and event times.
type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The axes every adaptive figure shares: t from 0 to `t_end`, ζ from 0 to just above 1.
fn zeta_chart<'a, 'b>(
    body: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    t_end: f64,
    y_desc: &str,
) -> Result<Chart<'a, 'b>> {
    let mut chart = ChartBuilder::on(body)
        .margin(12)
        .margin_right(24)
        .x_label_area_size(42)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, 0.0..1.02)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(242, 242, 242))
        .bold_line_style(RGBColor(215, 215, 215))
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style(font(14.0))
        .axis_desc_style(font(15.0))
        .draw()?;
    Ok(chart)
}

fn figure_with(path: &Path, x: &ExperimentResult, legend: [&str; 2], lines: &[String], ev: &[f64]) -> Result<()> {
    ensure_font()?;
    let (a, b) = (x.static_runs.curve(), x.adaptive_runs.curve());
    let legend = vec![(legend[0].to_string(), colour(3)), (legend[1].to_string(), colour(0))];
    let lines: Vec<&str> = lines.iter().map(String::as_str).collect();
    let (w, h) = (1000u32, 520 + header_h(2, 2) + footer_h(lines.len()));
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE)?;
    let body = header(&root, &format!("Adaptive layer 1: {}", x.title), &legend, 2)?;
    let body = footer(&body, &lines)?;
    let t_end = a.t_s.last().copied().unwrap_or(1.0);
    let mut chart = zeta_chart(&body, t_end, "ζ(t)")?;
    for &t in ev {
        chart.draw_series(DashedLineSeries::new([(t, 0.0), (t, 1.02)], 6, 4, RGBColor(120, 120, 120).into()))?;
    }
    for (c, col) in [(&a, colour(3)), (&b, colour(0))] {
        chart.draw_series(LineSeries::new(c.t_s.iter().copied().zip(c.zeta.iter().copied()), col.stroke_width(2)))?;
    }
    root.present()?;
    Ok(())
}

/// Writes the summary, the curves and the figures into `out`; returns the files.
pub fn write_results(
    results: &[ExperimentResult],
    config: &Config,
    scenario: &str,
    l: usize,
    out: &Path,
    figures: bool,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut files = Vec::new();
    let summary = out.join("adaptive-summary.md");
    std::fs::write(&summary, summary_markdown(results, scenario, l, config))?;
    files.push(summary);
    for x in results {
        let csv = out.join(format!("adaptive-{}.csv", x.name));
        std::fs::write(&csv, curves_csv(x))?;
        files.push(csv);
        if figures {
            let png = out.join(format!("adaptive-{}.png", x.name));
            figure(&png, x, scenario, l).with_context(|| format!("drawing {}", png.display()))?;
            files.push(png);
        }
    }
    Ok(files)
}

/// Experiment (d): automatic ℓ. Per scenario, over its starts: the ℓ the criterion picks
/// (`coverage_core::auto_l`) and, at that ℓ, the run's steady ζ (mean over the run's second
/// half) and mean travel per robot, summed in start order.
pub struct AutoLRow {
    pub scenario: String,
    pub starts: usize,
    /// ℓ chosen → starts.
    pub chosen: std::collections::BTreeMap<usize, usize>,
    steady_zeta_sum: f64,
    travel_m_sum: f64,
}

pub fn run_auto_l(config: &Config, starts: usize, duration_s: f64) -> Result<Vec<AutoLRow>> {
    let jobs: Vec<(usize, usize)> =
        (0..config.scenarios.len()).flat_map(|s| (0..starts).map(move |k| (s, k))).collect();
    let zero = std::iter::empty::<f64>().sum::<f64>();
    let mut rows: Vec<AutoLRow> = config
        .scenarios
        .iter()
        .map(|s| AutoLRow {
            scenario: s.name.clone(),
            starts: 0,
            chosen: Default::default(),
            steady_zeta_sum: zero,
            travel_m_sum: zero,
        })
        .collect();
    let work = |&(s, start): &(usize, usize)| -> Result<(usize, usize, f64, f64)> {
        let name = &config.scenarios[s].name;
        let sc = prepare(config, name, &[])?;
        let a = coverage_core::auto_l::choose(config, &sc, start);
        let sc = prepare(config, name, &[a.chosen])?;
        let r = coverage_core::experiment::run_one(config, &sc, a.chosen, start, duration_s);
        let half = duration_s / 2.0;
        let z: Vec<f64> =
            r.samples.t_s.iter().zip(&r.samples.zeta).filter(|(t, _)| **t >= half).map(|(_, z)| *z).collect();
        let steady = z.iter().sum::<f64>() / z.len().max(1) as f64;
        let travel = r.travel_m.iter().sum::<f64>() / r.travel_m.len().max(1) as f64;
        Ok((s, a.chosen, steady, travel))
    };
    let threads = rayon::current_num_threads();
    stream(jobs.iter(), threads, 2 * threads, Order::Items, &work, &mut |row| {
        let (s, l, steady, travel) = row?;
        let r = &mut rows[s];
        r.starts += 1;
        *r.chosen.entry(l).or_insert(0) += 1;
        r.steady_zeta_sum += steady;
        r.travel_m_sum += travel;
        Ok::<(), anyhow::Error>(())
    })?;
    Ok(rows)
}

/// The Markdown summary of experiment (d).
pub fn auto_l_markdown(rows: &[AutoLRow], duration_s: f64) -> String {
    let mut s = String::from("# Automatic ℓ\n\n");
    let _ = writeln!(
        s,
        "Each start runs {duration_s} s headless with the ℓ that `allocation.regions: auto` picks for it \
         (docs/adaptive.md). Steady ζ: the mean over the second half of a run; travel: per robot.\n"
    );
    let _ = writeln!(s, "| scenario | starts | ℓ chosen (starts) | steady ζ, mean | travel per robot (m), mean |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for r in rows.iter().filter(|r| r.starts > 0) {
        let chosen: Vec<String> = r.chosen.iter().map(|(l, c)| format!("{l} ({c})")).collect();
        let m = r.starts as f64;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} | {:.1} |",
            r.scenario,
            r.starts,
            chosen.join(", "),
            r.steady_zeta_sum / m,
            r.travel_m_sum / m
        );
    }
    s
}

/// Experiment (c): the targeted grids replaced at `at_s` by the config's target set `set`, on
/// every start, with the map taken (re-clustered and re-allocated, φ carried over on the squares
/// that stay targeted) and ignored (the robots keep the plan made before deployment). From
/// `at_s` on, ζ of both variants is that of the new grids. In the result, `static_runs` ignore
/// the map and `adaptive_runs` take it.
pub fn run_holes(
    config: &Config,
    scenario: &str,
    l: usize,
    starts: usize,
    duration_s: f64,
    set: &str,
    at_s: f64,
) -> Result<(ExperimentResult, HolesInfo)> {
    let targets = config.targets(set).with_context(|| format!("--holes {set}"))?;
    normalise_targets(&config.field(), &targets).map_err(|e| anyhow::anyhow!("--holes {set}: {e}"))?;
    if !(at_s.is_finite() && at_s > 0.0 && at_s < duration_s) {
        anyhow::bail!("--holes-at-s {at_s}: must lie inside the run (0, {duration_s}) s");
    }
    let sc: PreparedScenario = prepare(config, scenario, &[l])?;
    let before: std::collections::BTreeSet<_> = sc.targets.iter().copied().collect();
    let info = HolesInfo {
        set: set.to_string(),
        at_s,
        old: sc.targets.len(),
        new: targets.len(),
        kept: targets.iter().filter(|g| before.contains(g)).count(),
    };
    let jobs: Vec<(usize, bool)> = (0..starts).flat_map(|s| [(s, false), (s, true)]).collect();
    let mut v = [Variant::new(), Variant::new()];
    run_into(&jobs, &mut v, &|&(s, replace)| {
        let change = HolesChange { t_s: at_s, targets: targets.clone(), replace };
        (usize::from(replace), run_adaptive_holes(config, &sc, l, s, duration_s, &[], false, Some(&change)))
    });
    let [ignored, taken] = v;
    let result = ExperimentResult {
        name: "holes",
        title: "the targeted grids replaced",
        static_runs: ignored,
        adaptive_runs: taken,
    };
    Ok((result, info))
}

/// The replacement of experiment (c).
pub struct HolesInfo {
    pub set: String,
    pub at_s: f64,
    /// Targeted grids before, after, and in both.
    pub old: usize,
    pub new: usize,
    pub kept: usize,
}

/// The Markdown summary of experiment (c).
pub fn holes_markdown(x: &ExperimentResult, h: &HolesInfo, scenario: &str, l: usize) -> String {
    let mut s = String::from("# Adaptive layer 1: the targeted grids replaced\n\n");
    let _ = writeln!(
        s,
        "Scenario `{scenario}`, ℓ = {l}, {} starts each, headless. At t = {} s the {} targeted grids become the \
         {} grids of the config's target set `{}` ({} grids in both). Map taken: re-clustered (K-means, the \
         config's seed), the robots re-allocated by M-ACO from their positions, φ carried over on the squares \
         that stay targeted, new squares at φ̂. Map ignored: the plan made before deployment stays. From t = {} s \
         on, ζ is that of the new grids in both variants (ignored: measured on the partition the allocator \
         would have made, counting every robot's sensing set).\n",
        x.static_runs.runs, h.at_s, h.old, h.new, h.set, h.kept, h.at_s
    );
    let end = x.static_runs.t_end_s.unwrap_or(h.at_s);
    let mid = h.at_s + (end - h.at_s) / 2.0;
    let _ = writeln!(
        s,
        "| variant | mean ζ, 0–{a:.0} s | mean ζ, {a:.0}–{m:.0} s | mean ζ, {m:.0}–{e:.0} s | ζ(end) | new versions per run |",
        a = h.at_s,
        m = mid,
        e = end
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for (name, runs) in [("map ignored (the paper's plan)", &x.static_runs), ("map taken", &x.adaptive_runs)] {
        let c = runs.curve();
        let plans = runs.plans_per_run();
        let _ = writeln!(
            s,
            "| {name} | {:.4} | {:.4} | {:.4} | {:.4} | {plans:.2} |",
            window_mean(&c, 0.0, h.at_s),
            window_mean(&c, h.at_s, mid),
            window_mean(&c, mid, end),
            c.zeta.last().copied().unwrap_or(f64::NAN),
        );
    }
    s
}

/// Writes experiment (c)'s summary, curves and figure into `out`; returns the files.
pub fn write_holes(
    x: &ExperimentResult,
    h: &HolesInfo,
    scenario: &str,
    l: usize,
    out: &Path,
    figures: bool,
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let summary = out.join("holes-summary.md");
    std::fs::write(&summary, holes_markdown(x, h, scenario, l))?;
    let csv = out.join("adaptive-holes.csv");
    let (a, b) = (x.static_runs.curve(), x.adaptive_runs.curve());
    let mut text = String::from("t_s,zeta_map_ignored,zeta_map_taken\n");
    for k in 0..a.t_s.len().min(b.t_s.len()) {
        let _ = writeln!(text, "{:.3},{:.6},{:.6}", a.t_s[k], a.zeta[k], b.zeta[k]);
    }
    std::fs::write(&csv, text)?;
    let mut files = vec![summary, csv];
    if figures {
        let png = out.join("adaptive-holes.png");
        let lines = [
            format!(
                "Mean ζ(t) over {} starts of {scenario}, ℓ = {l}. At {} s (dashed) the {} targeted grids are",
                x.static_runs.runs, h.at_s, h.old
            ),
            format!(
                "replaced by the {} grids of target set '{}' ({} in both); from then on ζ is that of the new grids.",
                h.new, h.set, h.kept
            ),
            "Map taken: re-clustered and re-allocated from the robots' positions, φ carried over on kept squares."
                .to_string(),
            "Map ignored: the robots keep their regions (every robot's sensing counts). Lower is better covered."
                .to_string(),
        ];
        figure_with(
            &png,
            x,
            ["map ignored (the paper's plan)", "map taken (re-cluster, re-allocate)"],
            &lines,
            &[h.at_s],
        )
        .with_context(|| format!("drawing {}", png.display()))?;
        files.push(png);
    }
    Ok(files)
}

/// Experiment (e): a long mission with batteries. The variants, in order: no batteries (the
/// paper, the reference), batteries with the static plan (a charging robot's region is left to
/// its teammates), batteries with online re-allocation (the others cover it).
pub struct BatteryResult {
    pub variants: Vec<(&'static str, Variant)>,
    pub config: Config,
}

pub const BATTERY_VARIANTS: [&str; 3] =
    ["no batteries (the paper)", "batteries, static plan", "batteries, re-allocation"];

/// Runs experiment (e) on `starts` starts of `scenario` with ℓ = `l` for `duration_s`, with
/// `config`'s `adaptive.battery` parameters (turned on) and `adaptive.reallocation` rules.
pub fn run_battery(config: &Config, scenario: &str, l: usize, starts: usize, duration_s: f64) -> Result<BatteryResult> {
    let mut cfg = config.clone();
    cfg.adaptive.reallocation.enabled = true;
    cfg.adaptive.battery.enabled = true;
    cfg.validate().map_err(|e| anyhow::anyhow!("--battery: {e}"))?;
    let mut off = cfg.clone();
    off.adaptive.battery.enabled = false;
    let sc: PreparedScenario = prepare(&cfg, scenario, &[l])?;
    let jobs: Vec<(usize, usize)> = (0..starts).flat_map(|s| [(s, 0), (s, 1), (s, 2)]).collect();
    let mut v = [Variant::new(), Variant::new(), Variant::new()];
    run_into(&jobs, &mut v, &|&(s, v)| {
        let c = if v == 0 { &off } else { &cfg };
        (v, run_adaptive(c, &sc, l, s, duration_s, &[], v == 2))
    });
    let variants = BATTERY_VARIANTS.iter().copied().zip(v).collect();
    Ok(BatteryResult { variants, config: cfg })
}

/// Over the runs of one variant, per robot: mean charging time, mean time away, mean flights
/// home, least energy, least energy at a landing, largest delay of a flight home.
fn robot_battery_rows(v: &Variant) -> Vec<(f64, f64, f64, f64, f64, f64)> {
    let m = v.runs.max(1) as f64;
    v.battery.iter().map(|b| (b.0 / m, b.1 / m, b.2 / m, b.3, b.4, b.5)).collect()
}

/// The Markdown summary of experiment (e).
pub fn battery_markdown(x: &BatteryResult, scenario: &str, l: usize) -> String {
    let b = &x.config.adaptive.battery;
    let r = &x.config.adaptive.reallocation;
    let starts = x.variants.first().map_or(0, |v| v.1.runs);
    let end = x.variants.first().and_then(|v| v.1.t_end_s).unwrap_or(0.0);
    let mut s = String::from("# Adaptive layer 1: batteries and charging\n\n");
    let _ = writeln!(
        s,
        "Scenario `{scenario}`, ℓ = {l}, {starts} starts each, {end:.0} s, headless. Batteries of {} Wh, \
         {} W hovering + {} J/m travelled, reserve {} of the capacity, charging at {} W, robot i of n starting at \
         (1 − {}·i/n) of the capacity; landing within {} m of the base. Re-allocation: left at once when flying \
         home, back after {} s of steady reports once charged, at most one re-allocation per {} s.\n",
        b.capacity_wh,
        b.hover_power_w,
        b.travel_energy_j_per_m,
        b.reserve_fraction,
        b.charge_power_w,
        b.initial_spread_fraction,
        b.landing_radius_m,
        r.rejoin_after_s,
        r.min_interval_s
    );
    // ζ over 0–300 s, 300–900 s and 900 s to the end, each window cut at the end and left out
    // once it would start there (a shorter run has fewer columns).
    let windows: Vec<(f64, f64)> = [(0.0, 300.0), (300.0, 900.0), (900.0, f64::INFINITY)]
        .into_iter()
        .filter(|w| w.0 < end)
        .map(|(a, b)| (a, b.min(end)))
        .collect();
    let heads: Vec<String> = windows
        .iter()
        .enumerate()
        .map(|(i, (a, b))| format!("{}{a:.0}–{b:.0} s", if i == 0 { "mean ζ, " } else { "" }))
        .collect();
    let _ = writeln!(
        s,
        "| variant | {} | whole run | flights home per robot | charging per robot (s) | away per robot (s) | least energy (J) | least at landing (J) | largest delay home (s) | re-allocations per run |",
        heads.join(" | ")
    );
    let _ = writeln!(s, "|---|{}---|---|---|---|---|---|---|---|", "---|".repeat(windows.len()));
    for (name, runs) in &x.variants {
        let c = runs.curve();
        let plans = runs.plans_per_run();
        let rows = robot_battery_rows(runs);
        let cells = if rows.is_empty() {
            "– | – | – | – | – | –".to_string()
        } else {
            let k = rows.len() as f64;
            format!(
                "{:.2} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2}",
                rows.iter().map(|r| r.2).sum::<f64>() / k,
                rows.iter().map(|r| r.0).sum::<f64>() / k,
                rows.iter().map(|r| r.1).sum::<f64>() / k,
                rows.iter().map(|r| r.3).fold(f64::INFINITY, f64::min),
                rows.iter().map(|r| r.4).fold(f64::INFINITY, f64::min),
                rows.iter().map(|r| r.5).fold(f64::NEG_INFINITY, f64::max),
            )
        };
        let means: Vec<String> = windows.iter().map(|&(a, b)| format!("{:.4}", window_mean(&c, a, b))).collect();
        let _ = writeln!(
            s,
            "| {name} | {} | {:.4} | {cells} | {plans:.1} |",
            means.join(" | "),
            window_mean(&c, 0.0, end),
        );
    }
    let _ = writeln!(
        s,
        "\nPer robot (mean over the starts; least and largest over every start), capacity {:.0} J, reserve {:.0} J:\n",
        b.capacity_j(),
        b.reserve_j()
    );
    let _ = writeln!(
        s,
        "| variant | robot | start charge (J) | flights home | charging (s) | away (s) | least energy (J) | least at landing (J) | largest delay home (s) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|");
    for (name, runs) in x.variants.iter().skip(1) {
        let rows = robot_battery_rows(runs);
        for (i, r) in rows.iter().enumerate() {
            let _ = writeln!(
                s,
                "| {name} | {} | {:.0} | {:.2} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} |",
                i + 1,
                b.initial_energy_j(i, rows.len()),
                r.2,
                r.0,
                r.1,
                r.3,
                r.4,
                r.5
            );
        }
    }
    s
}

/// `t_s` and the mean ζ of each variant, one row a second.
pub fn battery_csv(x: &BatteryResult) -> String {
    let curves: Vec<MeanCurve> = x.variants.iter().map(|(_, r)| r.curve()).collect();
    let mut s = String::from("t_s,zeta_no_batteries,zeta_batteries_static,zeta_batteries_reallocation\n");
    let len = curves.iter().map(|c| c.t_s.len()).min().unwrap_or(0);
    for k in 0..len {
        let t = curves[0].t_s[k];
        if (t - t.round()).abs() > 1e-6 {
            continue;
        }
        let _ = write!(s, "{t:.0}");
        for c in &curves {
            let _ = write!(s, ",{:.6}", c.zeta[k]);
        }
        s.push('\n');
    }
    s
}

/// The figure of experiment (e): mean ζ(t) of the three variants, smoothed over 10 s.
pub fn battery_figure(path: &Path, x: &BatteryResult, scenario: &str, l: usize) -> Result<()> {
    ensure_font()?;
    let curves: Vec<MeanCurve> = x.variants.iter().map(|(_, r)| r.curve()).collect();
    let cols = [colour(7), colour(3), colour(0)];
    let legend: Vec<(String, RGBColor)> = x.variants.iter().zip(cols).map(|((n, _), c)| (n.to_string(), c)).collect();
    let b = &x.config.adaptive.battery;
    let starts = x.variants.first().map_or(0, |v| v.1.runs);
    let least = x.variants.iter().map(|(_, v)| v.least_energy_j).fold(f64::INFINITY, f64::min);
    let lines = [
        format!(
            "Mean ζ(t) over {starts} starts of {scenario}, ℓ = {l}, each point the mean of the 10 s before it. Lower is better covered."
        ),
        format!(
            "Batteries of {} Wh ({} W hovering, {} J/m), home when the energy to fly there plus a {} reserve is left, charging at {} W.",
            b.capacity_wh, b.hover_power_w, b.travel_energy_j_per_m, b.reserve_fraction, b.charge_power_w
        ),
        "Static plan: a charging robot's region is left to its teammates; re-allocation: the others share the regions."
            .to_string(),
        format!(
            "Least energy of any robot over every run: {least:.0} J of {:.0} J (reserve {:.0} J): no robot ran empty.",
            b.capacity_j(),
            b.reserve_j()
        ),
    ];
    let lines: Vec<&str> = lines.iter().map(String::as_str).collect();
    let (w, h) = (1100u32, 520 + header_h(3, 3) + footer_h(lines.len()));
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE)?;
    let body = header(&root, "Adaptive layer 1: a 30-minute mission with batteries", &legend, 3)?;
    let body = footer(&body, &lines)?;
    let t_end = curves.first().and_then(|c| c.t_s.last().copied()).unwrap_or(1.0);
    let mut chart = zeta_chart(&body, t_end, "ζ(t), 10 s mean")?;
    for (c, col) in curves.iter().zip(cols) {
        let pts: Vec<(f64, f64)> = (0..c.t_s.len())
            .step_by(10)
            .map(|k| {
                let t = c.t_s[k];
                (t, window_mean(c, (t - 10.0).max(0.0), t))
            })
            .collect();
        chart.draw_series(LineSeries::new(pts, col.stroke_width(2)))?;
    }
    root.present()?;
    Ok(())
}

/// Writes experiment (e)'s summary, curves and figure into `out`; returns the files.
pub fn write_battery(x: &BatteryResult, scenario: &str, l: usize, out: &Path, figures: bool) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let summary = out.join("battery-summary.md");
    std::fs::write(&summary, battery_markdown(x, scenario, l))?;
    let csv = out.join("adaptive-battery.csv");
    std::fs::write(&csv, battery_csv(x))?;
    let mut files = vec![summary, csv];
    if figures {
        let png = out.join("adaptive-battery.png");
        battery_figure(&png, x, scenario, l).with_context(|| format!("drawing {}", png.display()))?;
        files.push(png);
    }
    Ok(files)
}
