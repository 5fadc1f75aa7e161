//! The headless experiment: scenarios × ℓ × starts, each a full run of both layers, and the
//! pieces (prepare, allocate, record) that the DDS nodes reuse so both produce the same record.

use crate::config::{Config, SweepPoint};
use crate::coverage::ControllerParams;
use crate::density::DensityModel;
use crate::geom::{GridCell, Vec2};
use crate::layer1::Layer1Plan;
use crate::record::{um, RunRecord, Samples, Seeds};
use crate::steps::{run_steps, StepPlan, Stepper};
use crate::world::{assign, density_models, partition, robot_tasks, Assignment, Partition, World};
use rayon::prelude::*;

/// An experiment could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Config(#[from] crate::ConfigError),
    /// A [`RunTap`] failed (its error names what failed).
    #[error("{0}")]
    Tap(Box<dyn std::error::Error + Send + Sync>),
    /// The preparation of a scenario failed; every run of the scenario reports the one error.
    #[error(transparent)]
    Prepare(Arc<ExperimentError>),
}

type Result<T> = std::result::Result<T, ExperimentError>;

macro_rules! bail {
    ($($t:tt)*) => { return Err(ExperimentError::Invalid(format!($($t)*))) };
}
use std::collections::BTreeMap;
use std::sync::{Arc, OnceLock};
use std::time::Instant;

/// Layer 1's partition for one ℓ with its density models (shared by every start).
pub struct PreparedPartition {
    pub partition: Partition,
    pub models: Vec<Arc<DensityModel>>,
}

/// A scenario resolved once: grids, radii, and one partition per ℓ.
pub struct PreparedScenario {
    pub name: String,
    pub targets: Vec<GridCell>,
    pub radii: Vec<f64>,
    pub seeds: Seeds,
    pub partitions: BTreeMap<usize, PreparedPartition>,
}

/// Resolves a scenario and builds its partitions (K-means, hulls, density models) for each ℓ.
pub fn prepare(config: &Config, name: &str, ls: &[usize]) -> Result<PreparedScenario> {
    let Some(sc) = config.scenario(name) else {
        let names: Vec<&str> = config.scenarios.iter().map(|s| s.name.as_str()).collect();
        bail!("no scenario named '{name}' (the config has: {})", names.join(", "));
    };
    let r = config.resolve(sc)?;
    let n = r.radii.len();
    for &l in ls {
        if l < 1 || l > n || l > r.targets.len() {
            bail!("--regions {l}: ℓ must satisfy 1 ≤ ℓ ≤ min(n = {n}, m = {}) for scenario '{name}'", r.targets.len());
        }
    }
    let field = config.field();
    let seeds = scenario_seeds(config, sc);
    let partitions = ls
        .par_iter()
        .map(|&l| {
            let p = partition(&field, &r.targets, l, config.allocation.kmeans_seed);
            let models = density_models(&field, &r.targets, &p.regions, &config.density, config.simulation.dt_s);
            (l, PreparedPartition { partition: p, models })
        })
        .collect();
    Ok(PreparedScenario { name: r.name, targets: r.targets, radii: r.radii, seeds, partitions })
}

/// The seeds a scenario's runs record: its target set's, K-means', M-ACO's and the bases'.
pub fn scenario_seeds(config: &Config, sc: &crate::config::ScenarioConfig) -> Seeds {
    let ts = config.target_sets.get(&sc.targets);
    Seeds {
        targets: ts
            .and_then(|ts| ts.uniform.as_ref().map(|u| u.seed).or(ts.clustered.as_ref().map(|c| c.seed)))
            .unwrap_or(0),
        kmeans: config.allocation.kmeans_seed,
        maco: config.allocation.maco.seed,
        bases: config.bases.random.as_ref().map_or(0, |b| b.seed),
    }
}

/// The controller gains of a config.
pub fn controller_params(config: &Config) -> ControllerParams {
    ControllerParams { approach_gain: config.control.approach_gain_per_s, cbf: config.control.cbf.clone() }
}

/// Layer 1 for one start: the M-ACO allocation (and the optimum if configured).
pub fn allocate_start(config: &Config, sc: &PreparedScenario, l: usize, start: usize) -> (Vec<Vec2>, Assignment) {
    let bases = config.bases(start, sc.radii.len());
    let p = &sc.partitions[&l].partition;
    let a = assign(&p.regions, &bases, &sc.radii, &config.allocation.maco, config.allocation.exhaustive_optimum);
    (bases, a)
}

/// A fresh world for one start, robots at their bases.
pub fn build_world(config: &Config, sc: &PreparedScenario, l: usize, bases: &[Vec2], a: &Assignment) -> World {
    let pp = &sc.partitions[&l];
    let tasks = robot_tasks(&pp.partition.regions, &sc.radii, &a.maco.region_of_robot);
    World::new(&pp.models, tasks, bases, controller_params(config), config.simulation.dt_s)
}

/// Accumulates a run's samples from a stepping world.
pub struct Recorder {
    pub samples: Samples,
}

impl Recorder {
    pub fn new(n: usize, l: usize) -> Recorder {
        Recorder {
            samples: Samples {
                zeta_regions: vec![Vec::new(); l],
                x: vec![Vec::new(); n],
                y: vec![Vec::new(); n],
                ..Samples::default()
            },
        }
    }

    /// Records ζ and the positions at time `t`.
    pub fn sample(&mut self, t: f64, zeta: f64, zeta_regions: &[f64], pos: &[Vec2]) {
        let s = &mut self.samples;
        s.t_s.push(um(t));
        s.zeta.push(zeta);
        for (j, z) in zeta_regions.iter().enumerate() {
            s.zeta_regions[j].push(*z);
        }
        for (i, p) in pos.iter().enumerate() {
            s.x[i].push(um(p.x));
            s.y[i].push(um(p.y));
        }
    }

    pub fn sample_world(&mut self, w: &World) {
        let (z, zr) = w.coverage_ratio();
        self.sample(w.time_s(), z, &zr, w.positions());
    }
}

/// Layer 1 of one start as a [`Layer1Plan`]: what the allocator publishes and every engine runs.
pub fn layer1_plan(config: &Config, sc: &PreparedScenario, l: usize, start: usize) -> Layer1Plan {
    let (bases, a) = allocate_start(config, sc, l, start);
    plan_of(config, sc, l, start, bases, &a)
}

/// The [`Layer1Plan`] of an allocation already made.
pub fn plan_of(
    config: &Config,
    sc: &PreparedScenario,
    l: usize,
    start: usize,
    bases: Vec<Vec2>,
    a: &Assignment,
) -> Layer1Plan {
    let field = config.field();
    Layer1Plan {
        scenario: sc.name.clone(),
        start,
        version: 1,
        targets: sc.targets.iter().map(|c| field.cell_centre(*c)).collect(),
        field,
        dt_s: config.simulation.dt_s,
        record_every: config.simulation.record_every(),
        density: config.density.clone(),
        control: controller_params(config),
        battery: config.adaptive.battery.enabled.then(|| config.adaptive.battery.clone()),
        seeds: sc.seeds.clone(),
        regions: sc.partitions[&l].partition.regions.clone(),
        radii: sc.radii.clone(),
        bases,
        region_of_robot: a.maco.region_of_robot.clone(),
        efficiency_maco: a.maco.efficiency,
        efficiency_optimum: a.optimum.as_ref().map(|o| o.efficiency),
    }
}

/// The static part of a record (layer 1 and metrics); samples and end results are filled by the caller.
pub fn record_skeleton(
    config: &Config,
    sc: &PreparedScenario,
    l: usize,
    start: usize,
    bases: &[Vec2],
    a: &Assignment,
    duration_s: f64,
) -> RunRecord {
    plan_of(config, sc, l, start, bases.to_vec(), a).record_skeleton(duration_s)
}

/// Sees a headless run step by step (a bag of the run is written from it).
pub trait RunObserver {
    /// The world at step k = `w.step_index()` (0 to the last step), before it steps.
    fn state(&mut self, w: &World);
    /// The step just taken (step `w.step_index() − 1`, its outputs in `w.last_outputs()`).
    fn stepped(&mut self, w: &World);
}

/// Opens an observer for each run of [`PreparedExperiment::run_all_tapped`] and closes it after
/// the run (a bag per run is written this way); called on the worker threads.
pub trait RunTap: Sync {
    type Observer: RunObserver;
    type Error: std::error::Error + Send + Sync + 'static;
    /// The observer of run `id` (of `config`, its sweep point's config).
    fn open(
        &self,
        id: RunId,
        config: &Config,
        sc: &PreparedScenario,
    ) -> std::result::Result<Self::Observer, Self::Error>;
    /// Ends run `id`'s observer once the run is complete.
    fn close(&self, id: RunId, observer: Self::Observer) -> std::result::Result<(), Self::Error>;
}

/// A [`RunTap`] that observes nothing.
pub struct NoTap;

impl RunObserver for NoTap {
    fn state(&mut self, _: &World) {}
    fn stepped(&mut self, _: &World) {}
}

impl RunTap for NoTap {
    type Observer = NoTap;
    type Error = std::convert::Infallible;
    fn open(&self, _: RunId, _: &Config, _: &PreparedScenario) -> std::result::Result<NoTap, Self::Error> {
        Ok(NoTap)
    }
    fn close(&self, _: RunId, _: NoTap) -> std::result::Result<(), Self::Error> {
        Ok(())
    }
}

/// One complete headless run of `duration_s` (the config's unless overridden).
pub fn run_one(config: &Config, sc: &PreparedScenario, l: usize, start: usize, duration_s: f64) -> RunRecord {
    run_one_observed(config, sc, l, start, duration_s, None)
}

/// [`run_one`], shown to `observer` at every step.
pub fn run_one_observed(
    config: &Config,
    sc: &PreparedScenario,
    l: usize,
    start: usize,
    duration_s: f64,
    observer: Option<&mut dyn RunObserver>,
) -> RunRecord {
    let t0 = Instant::now();
    let (bases, a) = allocate_start(config, sc, l, start);
    let mut w = build_world(config, sc, l, &bases, &a);
    /// The run's record, and the observer shown every state.
    struct Recording<'o> {
        rec: Recorder,
        observer: Option<&'o mut dyn RunObserver>,
    }
    impl Stepper for Recording<'_> {
        fn after(&mut self, w: &mut World, _: u64) {
            if let Some(o) = self.observer.as_deref_mut() {
                o.stepped(w);
                o.state(w);
            }
        }
        fn record(&mut self, w: &World, k: u64) {
            self.rec.sample_world(w);
            if k == 0 {
                if let Some(o) = self.observer.as_deref_mut() {
                    o.state(w);
                }
            }
        }
    }
    let mut s = Recording { rec: Recorder::new(bases.len(), l), observer };
    run_steps(&mut w, StepPlan::of(&config.simulation, duration_s), &mut s);
    let rec = s.rec;
    let mut r = record_skeleton(config, sc, l, start, &bases, &a, duration_s);
    r.samples = rec.samples;
    r.travel_m = w.travel().to_vec();
    r.min_distance_m = w.min_distance();
    r.qp = w.cbf_stats().to_vec();
    r.wall_time_s = t0.elapsed().as_secs_f64();
    r
}

/// What `swarm experiment` runs.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExperimentPlan {
    pub scenarios: Vec<String>,
    pub regions: Vec<usize>,
    pub starts: usize,
    /// Run length; `None`: each sweep point's `simulation.duration_s`.
    pub duration_s: Option<f64>,
}

/// One run of an experiment, as indices: sweep point, scenario (into the plan's list), ℓ, start.
/// The derived order (point, scenario, ℓ, start) is the order of the run list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RunId {
    pub point: usize,
    pub scenario: usize,
    pub regions: usize,
    pub start: usize,
}

/// Slice `index` (1-based) of `count` disjoint slices of a run list: the runs whose position
/// in the list is `index − 1` modulo `count` (round robin, so every slice gets every ℓ).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// The whole list.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// Parses `K/N` with 1 ≤ K ≤ N.
    pub fn parse(s: &str) -> std::result::Result<Shard, ShardParseError> {
        let bad = || ShardParseError { input: s.into() };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = k.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// Whether position `i` of the run list belongs to this slice.
    pub fn contains(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

/// A `--shard` argument that is not `K/N` with 1 ≤ K ≤ N.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("--shard '{input}': expected K/N with 1 ≤ K ≤ N, for example 2/8")]
pub struct ShardParseError {
    pub input: String,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The run list of a plan over `points` sweep points, in [`RunId`] order, computed position by
/// position (a sweep of any length costs no memory per run).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunList {
    points: usize,
    scenarios: usize,
    regions: Vec<usize>,
    starts: usize,
}

impl RunList {
    pub fn new(plan: &ExperimentPlan, points: usize) -> RunList {
        RunList { points, scenarios: plan.scenarios.len(), regions: plan.regions.clone(), starts: plan.starts }
    }

    /// Number of runs (saturating: the config's limits keep it far below `usize::MAX`).
    pub fn len(&self) -> usize {
        self.points.saturating_mul(self.scenarios).saturating_mul(self.regions.len()).saturating_mul(self.starts)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The run at position `pos` (< [`RunList::len`]).
    pub fn get(&self, pos: usize) -> RunId {
        let start = pos % self.starts;
        let rest = pos / self.starts;
        let regions = self.regions[rest % self.regions.len()];
        let rest = rest / self.regions.len();
        RunId { point: rest / self.scenarios, scenario: rest % self.scenarios, regions, start }
    }

    /// The position of a run in the list, `None` if it is not in it.
    pub fn position(&self, id: RunId) -> Option<usize> {
        let l = self.regions.iter().position(|&l| l == id.regions)?;
        (id.point < self.points && id.scenario < self.scenarios && id.start < self.starts)
            .then(|| ((id.point * self.scenarios + id.scenario) * self.regions.len() + l) * self.starts + id.start)
    }

    /// Every run, in order.
    pub fn iter(&self) -> impl Iterator<Item = RunId> + Send + '_ {
        (0..self.len()).map(|p| self.get(p))
    }

    /// The positions and runs of one shard, in list order.
    pub fn shard(&self, shard: Shard) -> impl Iterator<Item = (usize, RunId)> + Send + '_ {
        (shard.index - 1..self.len()).step_by(shard.count).map(|p| (p, self.get(p)))
    }

    /// The number of runs in a shard.
    pub fn shard_len(&self, shard: Shard) -> usize {
        self.len().saturating_sub(shard.index - 1).div_ceil(shard.count)
    }
}

/// An experiment checked for running: every sweep point's config. Scenarios are prepared (layer
/// 1's partitions and density models) while their runs are run, and dropped after them.
pub struct PreparedExperiment {
    pub points: Vec<SweepPoint>,
    pub plan: ExperimentPlan,
}

/// Runs taken ahead of the slowest one still running, per thread (bounds the records in memory).
const WINDOW_PER_THREAD: usize = 2;

impl PreparedExperiment {
    /// Checks the plan against every sweep point: starts, run length, scenario names and ℓ.
    pub fn new(points: Vec<SweepPoint>, plan: &ExperimentPlan) -> Result<PreparedExperiment> {
        for p in &points {
            let c = &p.config;
            if plan.starts == 0 || plan.starts > c.start_count() {
                bail!("--starts {}: must be between 1 and the config's {} base sets", plan.starts, c.start_count());
            }
            let d = plan.duration_s.unwrap_or(c.simulation.duration_s);
            if !(d.is_finite() && d >= c.simulation.dt_s && d / c.simulation.dt_s <= 1e9) {
                bail!(
                    "--duration-s {d}: must be a number of seconds ≥ dt_s ({}) and at most 1e9 steps",
                    c.simulation.dt_s
                );
            }
            for name in &plan.scenarios {
                // Names and ℓ are checked for every point, even where this shard runs nothing.
                let Some(sc) = c.scenario(name) else {
                    let names: Vec<&str> = c.scenarios.iter().map(|s| s.name.as_str()).collect();
                    bail!("no scenario named '{name}' (the config has: {})", names.join(", "));
                };
                let r = c.resolve(sc)?;
                for &l in &plan.regions {
                    if l < 1 || l > r.radii.len() || l > r.targets.len() {
                        bail!(
                            "--regions {l}: ℓ must satisfy 1 ≤ ℓ ≤ min(n = {}, m = {}) for scenario '{name}'",
                            r.radii.len(),
                            r.targets.len()
                        );
                    }
                }
            }
        }
        Ok(PreparedExperiment { points, plan: plan.clone() })
    }

    /// The seeds a run records (checked by [`PreparedExperiment::new`]: its scenario exists).
    pub fn seeds(&self, id: RunId) -> Seeds {
        let c = &self.points[id.point].config;
        let sc = c.scenario(&self.plan.scenarios[id.scenario]).expect("checked by PreparedExperiment::new");
        scenario_seeds(c, sc)
    }

    /// The run length of a sweep point.
    pub fn duration_s(&self, point: usize) -> f64 {
        self.plan.duration_s.unwrap_or(self.points[point].config.simulation.duration_s)
    }

    /// One run of a prepared scenario: its point's config, with the point's swept values in the
    /// record, observed by `tap`'s observer of the run.
    fn run_tapped<T: RunTap>(&self, id: RunId, sc: &PreparedScenario, tap: &T) -> Result<RunRecord> {
        let tapped = |e: T::Error| ExperimentError::Tap(Box::new(e));
        let mut o = tap.open(id, &self.points[id.point].config, sc).map_err(tapped)?;
        let r = self.run_observed(id, sc, Some(&mut o));
        tap.close(id, o).map_err(tapped)?;
        Ok(r)
    }

    /// [`PreparedExperiment::run`], shown to `observer` at every step.
    pub fn run_observed(&self, id: RunId, sc: &PreparedScenario, observer: Option<&mut dyn RunObserver>) -> RunRecord {
        let p = &self.points[id.point];
        let mut r = run_one_observed(&p.config, sc, id.regions, id.start, self.duration_s(id.point), observer);
        r.sweep = p.values.clone();
        r
    }

    /// Runs `runs` on `threads` threads; `sink` gets each record on the calling thread as it
    /// finishes (in any order). A (sweep point, scenario) is prepared when its first run starts
    /// and dropped when its last one has finished, so with `runs` in list order each is prepared
    /// once and at most a few are held at a time; at most `WINDOW_PER_THREAD` runs per thread
    /// are in progress or waiting for `sink`. The first error of `sink` stops the runs.
    pub fn run_all<E: Send + From<ExperimentError>>(
        &self,
        runs: impl Iterator<Item = RunId> + Send,
        threads: usize,
        sink: &mut dyn FnMut(RunId, RunRecord) -> std::result::Result<(), E>,
    ) -> std::result::Result<(), E> {
        self.run_all_tapped(runs, threads, &NoTap, sink)
    }

    /// [`PreparedExperiment::run_all`], each run observed by `tap`'s observer of it; the first
    /// error of `tap` stops the runs as one of `sink` does.
    pub fn run_all_tapped<E: Send + From<ExperimentError>, T: RunTap>(
        &self,
        runs: impl Iterator<Item = RunId> + Send,
        threads: usize,
        tap: &T,
        sink: &mut dyn FnMut(RunId, RunRecord) -> std::result::Result<(), E>,
    ) -> std::result::Result<(), E> {
        type Cell = Arc<OnceLock<std::result::Result<PreparedScenario, Arc<ExperimentError>>>>;
        let mut current: Option<((usize, usize), Cell)> = None;
        // Runs in order share one cell per (point, scenario); the cell is dropped with its last run.
        let jobs = runs.map(move |id| {
            let key = (id.point, id.scenario);
            let cell = match &current {
                Some((k, c)) if *k == key => c.clone(),
                _ => {
                    let c: Cell = Arc::new(OnceLock::new());
                    current = Some((key, c.clone()));
                    c
                }
            };
            (id, cell)
        });
        let work = |(id, cell): (RunId, Cell)| -> Result<(RunId, RunRecord)> {
            let sc = cell.get_or_init(|| {
                prepare(&self.points[id.point].config, &self.plan.scenarios[id.scenario], &self.plan.regions)
                    .map_err(Arc::new)
            });
            match sc {
                Ok(sc) => Ok((id, self.run_tapped(id, sc, tap)?)),
                Err(e) => Err(ExperimentError::Prepare(e.clone())),
            }
        };
        let threads = threads.max(1);
        crate::par::stream(jobs, threads, WINDOW_PER_THREAD * threads, crate::par::Order::Finished, &work, &mut |r| {
            let (id, record) = r?;
            sink(id, record)
        })
    }
}
