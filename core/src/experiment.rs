//! The headless experiment: scenarios × ℓ × starts, each a full run of both layers, and the
//! pieces (prepare, allocate, record) that the DDS nodes reuse so both produce the same record.

use crate::config::{Config, SweepPoint};
use crate::coverage::ControllerParams;
use crate::density::DensityModel;
use crate::geom::{GridCell, Vec2};
use crate::layer1::Layer1Plan;
use crate::record::{um, RunRecord, Samples, Seeds};
use crate::world::{assign, density_models, partition, robot_tasks, Assignment, Partition, World};
use rayon::prelude::*;

/// An experiment could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Config(#[from] crate::ConfigError),
}

type Result<T> = std::result::Result<T, ExperimentError>;

macro_rules! bail {
    ($($t:tt)*) => { return Err(ExperimentError::Invalid(format!($($t)*))) };
}
use std::collections::BTreeMap;
use std::sync::Arc;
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
    let ts = &config.target_sets[&sc.targets];
    let seeds = Seeds {
        targets: ts.uniform.as_ref().map(|u| u.seed).or(ts.clustered.as_ref().map(|c| c.seed)).unwrap_or(0),
        kmeans: config.allocation.kmeans_seed,
        maco: config.allocation.maco.seed,
        bases: config.bases.random.as_ref().map_or(0, |b| b.seed),
    };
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

/// One complete headless run of `duration_s` (the config's unless overridden).
pub fn run_one(config: &Config, sc: &PreparedScenario, l: usize, start: usize, duration_s: f64) -> RunRecord {
    let t0 = Instant::now();
    let (bases, a) = allocate_start(config, sc, l, start);
    let mut w = build_world(config, sc, l, &bases, &a);
    let dt = config.simulation.dt_s;
    let steps = (duration_s / dt).round() as u64;
    let every = config.simulation.record_every();
    let mut rec = Recorder::new(bases.len(), l);
    rec.sample_world(&w);
    for k in 1..=steps {
        w.step();
        if k % every == 0 || k == steps {
            rec.sample_world(&w);
        }
    }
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
    pub fn parse(s: &str) -> std::result::Result<Shard, String> {
        let bad = || format!("--shard '{s}': expected K/N with 1 ≤ K ≤ N, for example 2/8");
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

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The whole run list of a plan over `points` sweep points, in [`RunId`] order.
pub fn run_list(plan: &ExperimentPlan, points: usize) -> Vec<RunId> {
    let mut v = Vec::with_capacity(points * plan.scenarios.len() * plan.regions.len() * plan.starts);
    for point in 0..points {
        for scenario in 0..plan.scenarios.len() {
            for &regions in &plan.regions {
                for start in 0..plan.starts {
                    v.push(RunId { point, scenario, regions, start });
                }
            }
        }
    }
    v
}

/// The runs of one shard, in list order.
pub fn shard_runs(list: &[RunId], shard: Shard) -> Vec<RunId> {
    list.iter().enumerate().filter(|(i, _)| shard.contains(*i)).map(|(_, r)| *r).collect()
}

/// An experiment resolved for running: every sweep point's config and prepared scenarios.
pub struct PreparedExperiment {
    pub points: Vec<SweepPoint>,
    /// `scenarios[point][scenario]`, prepared only where some run needs it.
    pub scenarios: Vec<Vec<Option<PreparedScenario>>>,
    pub plan: ExperimentPlan,
}

impl PreparedExperiment {
    /// Checks the plan against every sweep point and prepares what `runs` need.
    pub fn new(points: Vec<SweepPoint>, plan: &ExperimentPlan, runs: &[RunId]) -> Result<PreparedExperiment> {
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
        let mut need = vec![vec![false; plan.scenarios.len()]; points.len()];
        for r in runs {
            need[r.point][r.scenario] = true;
        }
        let scenarios = points
            .iter()
            .zip(&need)
            .map(|(p, need)| {
                plan.scenarios
                    .iter()
                    .zip(need)
                    .map(|(name, &n)| n.then(|| prepare(&p.config, name, &plan.regions)).transpose())
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(PreparedExperiment { points, scenarios, plan: plan.clone() })
    }

    /// The prepared scenario of a run (prepared by [`PreparedExperiment::new`] for its runs).
    pub fn scenario(&self, id: RunId) -> Option<&PreparedScenario> {
        self.scenarios.get(id.point)?.get(id.scenario)?.as_ref()
    }

    /// The run length of a sweep point.
    pub fn duration_s(&self, point: usize) -> f64 {
        self.plan.duration_s.unwrap_or(self.points[point].config.simulation.duration_s)
    }

    /// One run: its point's config, with the point's swept values in the record.
    pub fn run(&self, id: RunId) -> RunRecord {
        let p = &self.points[id.point];
        let sc = self.scenario(id).expect("run prepared by PreparedExperiment::new");
        let mut r = run_one(&p.config, sc, id.regions, id.start, self.duration_s(id.point));
        r.sweep = p.values.clone();
        r
    }

    /// Runs `runs` on all cores; `sink` gets each record as it finishes (in any order).
    pub fn run_all<E: Send>(
        &self,
        runs: &[RunId],
        sink: &(dyn Fn(RunId, RunRecord) -> std::result::Result<(), E> + Sync),
    ) -> std::result::Result<(), E> {
        runs.par_iter().try_for_each(|&id| sink(id, self.run(id)))
    }
}

/// Runs every (scenario, ℓ, start) of a config without a sweep on all cores; `tick` is called
/// once per finished run. Records come back grouped by scenario, ordered by (ℓ, start).
pub fn run_experiment(
    config: &Config,
    plan: &ExperimentPlan,
    tick: &(dyn Fn(&RunRecord) + Sync),
) -> Result<Vec<(String, Vec<RunRecord>)>> {
    let points = vec![SweepPoint { values: BTreeMap::new(), config: config.clone() }];
    let runs = run_list(plan, 1);
    let ex = PreparedExperiment::new(points, plan, &runs)?;
    let records = std::sync::Mutex::new(Vec::with_capacity(runs.len()));
    ex.run_all::<std::convert::Infallible>(&runs, &|id, r| {
        tick(&r);
        records.lock().expect("no panics while holding the lock").push((id, r));
        Ok(())
    })
    .unwrap_or_else(|e| match e {});
    let mut records = records.into_inner().expect("no panics while holding the lock");
    records.sort_by_key(|(id, _)| *id);
    let mut out: Vec<(String, Vec<RunRecord>)> = plan.scenarios.iter().map(|s| (s.clone(), Vec::new())).collect();
    for (id, r) in records {
        out[id.scenario].1.push(r);
    }
    Ok(out)
}

/// Data of Fig. 8: density maps and trajectories of one run over its first seconds.
#[derive(Clone, Debug)]
pub struct Fig8Data {
    pub scenario: String,
    pub regions: usize,
    pub field_min: [f64; 2],
    pub field_max: [f64; 2],
    pub grid_size_m: f64,
    pub targets: Vec<[f64; 2]>,
    pub hulls: Vec<Vec<[f64; 2]>>,
    pub centroids: Vec<[f64; 2]>,
    /// Raster geometry of each region.
    pub geoms: Vec<crate::density::RasterGeom>,
    /// φ of every cell of every region at the snapshot times.
    pub snapshots: Vec<(f64, Vec<Vec<f64>>)>,
    /// Positions per robot, every record interval, from t = 0.
    pub trajectories: Vec<Vec<[f64; 2]>>,
    pub radii: Vec<f64>,
    pub robot_region: Vec<usize>,
}

/// Runs Fig. 8's example: the clustered heterogeneous scenario (or the config's last), ℓ from
/// `allocation.regions`, start 0, for 45 s with snapshots at 0, 15, 30 and 45 s.
pub fn fig8_example(config: &Config) -> Result<Option<Fig8Data>> {
    let Some(sc) = config.scenario("clustered-heterogeneous").or(config.scenarios.last()) else { return Ok(None) };
    let (l, _) = crate::auto_l::resolve(config, &sc.name, 0)?;
    let prepared = prepare(config, &sc.name, &[l])?;
    let (bases, a) = allocate_start(config, &prepared, l, 0);
    let mut w = build_world(config, &prepared, l, &bases, &a);
    let dt = config.simulation.dt_s;
    let snap_every = (15.0 / dt).round() as u64;
    let end = 3 * snap_every;
    let every = config.simulation.record_every();
    let field = config.field();
    let mut snapshots = Vec::new();
    let mut traj: Vec<Vec<[f64; 2]>> = vec![Vec::new(); bases.len()];
    for k in 0..=end {
        if k % snap_every == 0 {
            snapshots.push((w.time_s(), w.densities().iter().map(|d| d.snapshot()).collect()));
        }
        if k % every == 0 {
            for (i, p) in w.positions().iter().enumerate() {
                traj[i].push([p.x, p.y]);
            }
        }
        if k < end {
            w.step();
        }
    }
    let pp = &prepared.partitions[&l];
    Ok(Some(Fig8Data {
        scenario: prepared.name.clone(),
        regions: l,
        field_min: [field.min.x, field.min.y],
        field_max: [field.max.x, field.max.y],
        grid_size_m: field.grid_size,
        targets: prepared.targets.iter().map(|c| field.cell_centre(*c)).map(|h| [h.x, h.y]).collect(),
        hulls: pp.partition.regions.iter().map(|r| r.hull.vertices.clone()).collect(),
        centroids: pp.partition.regions.iter().map(|r| [r.centroid.x, r.centroid.y]).collect(),
        geoms: pp.models.iter().map(|m| m.geom).collect(),
        snapshots,
        trajectories: traj,
        radii: prepared.radii.clone(),
        robot_region: a.maco.region_of_robot.clone(),
    }))
}
