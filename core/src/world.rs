//! The two layers put together: `plan` (layer 1) and [`World`] (layer 2, one `step` per dt).
//!
//! Order of operations in one step k → k+1 (the DDS system follows it exactly, so a lockstep
//! run over DDS reproduces this one bit for bit):
//! 1. every robot i, in id order: its region's density server cuts the patch of φ(·, k) on
//!    B_i ∩ Q^j; the controller integrates S_i from it with its teammates' poses at k,
//!    forms u_cov and filters it through its CBF-QP against every robot within 2R_i;
//! 2. every region: φ(·, k) → φ(·, k+1) by eq (6) with the sensing sets S_i at step k;
//! 3. every robot: p_i ← p_i + u_i·dt (ṗ = u), travel += ‖u_i‖·dt.

use crate::cbf::{CbfOutput, CbfStats};
use crate::coverage::{control, ControlInputs, ControlOutput, ControllerParams, RobotTask, Sensor};
use crate::density::{DensityModel, DensityParams, DensityState, Patch};
use crate::geom::{Field, GridCell, Vec2};
use crate::kmeans::{kmeans, KMeans};
use crate::maco::{exhaustive_optimum, maco, Allocation, AllocationProblem, MacoParams};
use crate::region::{build_regions, Region};
use std::collections::HashMap;
use std::sync::Arc;

/// Layer 1's partition of the targeted grids: K-means and the regions' hulls.
#[derive(Clone, Debug, PartialEq)]
pub struct Partition {
    pub kmeans: KMeans,
    pub regions: Vec<Region>,
}

/// K-means (fixed seed) and the convex hull of each cluster's squares.
pub fn partition(field: &Field, targets: &[GridCell], l: usize, kmeans_seed: u64) -> Partition {
    let centres: Vec<Vec2> = targets.iter().map(|c| field.cell_centre(*c)).collect();
    let km = kmeans(&centres, l, field, kmeans_seed);
    let regions = build_regions(field, targets, &km.labels, l);
    Partition { kmeans: km, regions }
}

/// Layer 1's allocation of robots to regions.
#[derive(Clone, Debug, PartialEq)]
pub struct Assignment {
    pub maco: Allocation,
    /// The exhaustive optimum of ε (n ≤ 8 and requested), for comparison.
    pub optimum: Option<Allocation>,
}

/// The M-ACO inputs for a partition and a team.
pub fn allocation_problem(regions: &[Region], bases: &[Vec2], radii: &[f64]) -> AllocationProblem {
    AllocationProblem {
        region_areas: regions.iter().map(|r| r.area).collect(),
        region_centroids: regions.iter().map(|r| r.centroid).collect(),
        robot_bases: bases.to_vec(),
        robot_areas: radii.iter().map(|r| std::f64::consts::PI * r * r).collect(),
    }
}

/// Runs M-ACO (and the exhaustive optimum when asked and n ≤ 8).
pub fn assign(
    regions: &[Region],
    bases: &[Vec2],
    radii: &[f64],
    params: &MacoParams,
    with_optimum: bool,
) -> Assignment {
    let problem = allocation_problem(regions, bases, radii);
    let m = maco(&problem, params);
    let optimum = if with_optimum { exhaustive_optimum(&problem) } else { None };
    Assignment { maco: m, optimum }
}

/// The density model of every region (shared by all runs of one partition).
pub fn density_models(
    field: &Field,
    targets: &[GridCell],
    regions: &[Region],
    params: &DensityParams,
    dt_s: f64,
) -> Vec<Arc<DensityModel>> {
    regions
        .iter()
        .map(|r| {
            let centres: Vec<Vec2> = r.grids.iter().map(|&g| field.cell_centre(targets[g])).collect();
            Arc::new(DensityModel::for_region(params, r, &centres, field, dt_s))
        })
        .collect()
}

/// The tasks of every robot from an allocation.
pub fn robot_tasks(regions: &[Region], radii: &[f64], region_of_robot: &[usize]) -> Vec<RobotTask> {
    region_of_robot
        .iter()
        .enumerate()
        .map(|(i, &j)| RobotTask {
            robot: i,
            radius: radii[i],
            region: j,
            hull: regions[j].hull.clone(),
            centroid: regions[j].centroid,
        })
        .collect()
}

/// Result of one step, per robot.
#[derive(Clone, Debug, PartialEq)]
pub struct StepReport {
    pub outputs: Vec<ControlOutput>,
}

/// Robots at or above this count use the spatial hash and rayon.
const LARGE_TEAM: usize = 64;

/// The headless layer-2 engine: robots, per-region densities, controllers.
pub struct World {
    dt: f64,
    step: u64,
    tasks: Vec<RobotTask>,
    params: ControllerParams,
    densities: Vec<DensityState>,
    /// Robots of each region in id order.
    region_robots: Vec<Vec<usize>>,
    pos: Vec<Vec2>,
    travel: Vec<f64>,
    stats: Vec<CbfStats>,
    min_distance: f64,
    last: Vec<ControlOutput>,
    /// Patch buffers reused from step to step.
    patch_bufs: Vec<Patch>,
    /// Which robots fly (all of them unless adaptive runs take some out): an inactive robot
    /// neither senses nor moves nor counts as an obstacle or a teammate.
    active: Vec<bool>,
    all_active: bool,
    /// A robot flying home (batteries): its base. It flies there with the CBF-QP filtering its
    /// command, counts as an obstacle, but senses nothing and is nobody's teammate.
    homing: Vec<Option<Vec2>>,
}

impl World {
    /// A world at step 0 with the robots at their bases.
    pub fn new(
        models: &[Arc<DensityModel>],
        tasks: Vec<RobotTask>,
        bases: &[Vec2],
        params: ControllerParams,
        dt: f64,
    ) -> World {
        let mut region_robots = vec![Vec::new(); models.len()];
        for t in &tasks {
            region_robots[t.region].push(t.robot);
        }
        let n = tasks.len();
        let mut w = World {
            dt,
            step: 0,
            tasks,
            params,
            densities: models.iter().map(|m| DensityState::new(m.clone())).collect(),
            region_robots,
            pos: bases.to_vec(),
            travel: vec![0.0; n],
            stats: vec![CbfStats::default(); n],
            min_distance: f64::INFINITY,
            last: Vec::new(),
            patch_bufs: Vec::new(),
            active: vec![true; n],
            all_active: true,
            homing: vec![None; n],
        };
        w.min_distance = w.current_min_distance();
        w
    }

    pub fn step_index(&self) -> u64 {
        self.step
    }
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.dt
    }
    pub fn positions(&self) -> &[Vec2] {
        &self.pos
    }
    pub fn travel(&self) -> &[f64] {
        &self.travel
    }
    pub fn cbf_stats(&self) -> &[CbfStats] {
        &self.stats
    }
    pub fn tasks(&self) -> &[RobotTask] {
        &self.tasks
    }
    pub fn densities(&self) -> &[DensityState] {
        &self.densities
    }
    /// Which robots fly.
    pub fn active(&self) -> &[bool] {
        &self.active
    }

    /// Takes robot `i` out (lost) or puts it back at `position` (returned), keeping its task.
    pub fn set_active(&mut self, i: usize, on: bool, position: Option<Vec2>) {
        if i >= self.active.len() {
            return;
        }
        self.active[i] = on;
        if let Some(p) = position {
            self.pos[i] = p;
        }
        self.all_active = self.active.iter().all(|&a| a);
        self.rebuild_region_robots();
    }

    /// Sends robot `i` home to `base` (`Some`, it keeps flying: see [`World::homing`]) or ends
    /// that (`None`; the caller then lands it with [`World::set_active`] or puts it back to work).
    pub fn set_homing(&mut self, i: usize, base: Option<Vec2>) {
        if i >= self.homing.len() {
            return;
        }
        self.homing[i] = base;
        if base.is_some() {
            self.active[i] = true;
            self.all_active = self.active.iter().all(|&a| a);
        }
        self.rebuild_region_robots();
    }

    /// Where each robot flying home is going (None: not flying home).
    pub fn homing(&self) -> &[Option<Vec2>] {
        &self.homing
    }

    /// A new allocation at the current step: `tasks` for every robot (`None`: the robot is
    /// out; a robot flying home keeps flying home), the partition's density `states` (carried
    /// or kept by the caller).
    pub fn reassign(&mut self, tasks: Vec<Option<RobotTask>>, states: Vec<DensityState>) {
        for (i, t) in tasks.into_iter().enumerate() {
            match t {
                Some(t) => {
                    self.tasks[i] = t;
                    self.active[i] = true;
                }
                None if self.homing[i].is_some() => {}
                None => self.active[i] = false,
            }
        }
        self.densities = states;
        self.all_active = self.active.iter().all(|&a| a);
        self.rebuild_region_robots();
    }

    fn rebuild_region_robots(&mut self) {
        let mut rr = vec![Vec::new(); self.densities.len()];
        for t in &self.tasks {
            if self.active[t.robot] && self.homing[t.robot].is_none() && t.region < rr.len() {
                rr[t.region].push(t.robot);
            }
        }
        self.region_robots = rr;
    }

    /// Outputs of the last step.
    pub fn last_outputs(&self) -> &[ControlOutput] {
        &self.last
    }
    /// Smallest distance between two robots seen so far (over every step).
    pub fn min_distance(&self) -> f64 {
        self.min_distance
    }

    /// ζ(t) = Σ_j ∫_{H^j} φ^j / Σ_j ∫_{H^j} φ̂^j, and the per-region ratios.
    pub fn coverage_ratio(&self) -> (f64, Vec<f64>) {
        let parts: Vec<(f64, f64)> = self.densities.iter().map(|d| d.coverage_integrals()).collect();
        zeta(&parts)
    }

    /// One controller evaluation for robot `i` at the current step (step 1 of the order).
    fn control_one(
        &self,
        i: usize,
        candidates: &[usize],
        scratch: &mut Vec<Vec2>,
        mut patch: Patch,
    ) -> (ControlOutput, Patch) {
        let t = &self.tasks[i];
        let p = self.pos[i];
        if let Some(base) = self.homing[i] {
            let others: Vec<Vec2> =
                candidates.iter().filter(|&&k| k != i && self.active[k]).map(|&k| self.pos[k]).collect();
            return (crate::battery::home_control(p, base, t.radius, &others, &self.params, scratch), patch);
        }
        let d = &self.densities[t.region];
        d.patch_into(p, t.radius, &mut patch);
        let teammates: Vec<Vec2> =
            self.region_robots[t.region].iter().filter(|&&k| k != i).map(|&k| self.pos[k]).collect();
        let others: Vec<Vec2> =
            candidates.iter().filter(|&&k| k != i && self.active[k]).map(|&k| self.pos[k]).collect();
        let inp = ControlInputs {
            position: p,
            teammates: &teammates,
            others: &others,
            patch: &patch,
            raster: &d.model().raster,
        };
        let out = control(t, &self.params, &inp, scratch);
        (out, patch)
    }

    /// Advances the world by one step (see the module doc for the order).
    pub fn step(&mut self) -> &[ControlOutput] {
        let n = self.pos.len();
        let results: Vec<(ControlOutput, Patch)> = if n < LARGE_TEAM {
            let all: Vec<usize> = (0..n).collect();
            let mut scratch = Vec::new();
            let mut bufs = std::mem::take(&mut self.patch_bufs);
            bufs.resize_with(n, Patch::default);
            bufs.into_iter()
                .enumerate()
                .map(|(i, b)| if self.active[i] { self.control_one(i, &all, &mut scratch, b) } else { idle(b) })
                .collect()
        } else {
            use rayon::prelude::*;
            let reach = self.tasks.iter().map(|t| 2.0 * t.radius).fold(0.0, f64::max);
            let hash = SpatialHash::new(&self.pos, reach);
            (0..n)
                .into_par_iter()
                .map_init(Vec::new, |scratch, i| {
                    if !self.active[i] {
                        return idle(Patch::default());
                    }
                    let cand = hash.near(self.pos[i]);
                    self.control_one(i, &cand, scratch, Patch::default())
                })
                .collect()
        };
        let (outputs, patches): (Vec<ControlOutput>, Vec<Patch>) = results.into_iter().unzip();
        // 2. density update with the sensing sets at step k (each patch holds φ(·, k) of its disc).
        let pos = &self.pos;
        let patches_ref = &patches;
        let tasks = &self.tasks;
        let update = |(d, robots): (&mut DensityState, &Vec<usize>)| {
            let team: Vec<(usize, f64)> = robots.iter().map(|&i| (i, tasks[i].radius)).collect();
            let ps: Vec<&Patch> = robots.iter().map(|&i| &patches_ref[i]).collect();
            step_region(d, &team, pos, &ps);
        };
        if n < LARGE_TEAM {
            self.densities.iter_mut().zip(&self.region_robots).for_each(update);
        } else {
            use rayon::prelude::*;
            self.densities.par_iter_mut().zip(self.region_robots.par_iter()).for_each(update);
        }
        // 3. kinematics.
        for (i, o) in outputs.iter().enumerate() {
            if self.active[i] {
                self.apply(i, &o.cbf);
            }
        }
        self.step += 1;
        self.min_distance = self.min_distance.min(self.current_min_distance());
        self.last = outputs;
        self.patch_bufs = patches;
        &self.last
    }

    fn apply(&mut self, i: usize, c: &CbfOutput) {
        integrate(&mut self.pos[i], &mut self.travel[i], c.u, self.dt);
        self.stats[i].record(c);
    }

    /// Smallest pairwise distance now (exact; hashed for large teams, where pairs farther
    /// apart than the largest 2R are not examined, and ∞ stands for "none that close").
    pub fn current_min_distance(&self) -> f64 {
        let n = self.pos.len();
        let mut best = f64::INFINITY;
        if !self.all_active {
            let live: Vec<Vec2> = (0..n).filter(|&i| self.active[i]).map(|i| self.pos[i]).collect();
            return min_pairwise_distance(&live);
        }
        if n < LARGE_TEAM {
            best = min_pairwise_distance(&self.pos);
        } else {
            let reach = self.tasks.iter().map(|t| 2.0 * t.radius).fold(0.0, f64::max);
            let hash = SpatialHash::new(&self.pos, reach);
            for i in 0..n {
                for j in hash.near(self.pos[i]) {
                    if j > i {
                        best = best.min((self.pos[i] - self.pos[j]).norm());
                    }
                }
            }
        }
        best
    }
}

/// The output of a robot that does not fly this step: no command, no sensing.
fn idle(patch: Patch) -> (ControlOutput, Patch) {
    let cbf = CbfOutput {
        u: Vec2::zeros(),
        kind: crate::cbf::SolveKind::Clamped,
        binding: 0,
        iterations: 0,
        status: crate::cbf::CbfStatus::Clamped,
    };
    (ControlOutput { u_cov: Vec2::zeros(), inside: false, integrals: Default::default(), cbf }, patch)
}

/// Step 2 of the order for one region: φ(·, k) → φ(·, k+1) by eq (6) with the sensing sets of
/// `team` ((robot, R_i) in id order) at `pos`, each robot's teammates in id order, and the
/// robots' patches of φ(·, k) (`patches[t]` for `team[t]`; may be empty: then φ is read from
/// the state). The one density step of every engine (headless and the density servers).
pub fn step_region(state: &mut DensityState, team: &[(usize, f64)], pos: &[Vec2], patches: &[&Patch]) {
    let mates: Vec<Vec<Vec2>> =
        team.iter().map(|&(i, _)| team.iter().filter(|&&(k, _)| k != i).map(|&(k, _)| pos[k]).collect()).collect();
    let sensors: Vec<Sensor<'_>> =
        team.iter().zip(&mates).map(|(&(i, r), m)| Sensor { position: pos[i], radius: r, neighbours: m }).collect();
    state.step(&sensors, patches);
}

/// Step 3 of the order for one robot: ṗ = u over dt, and the travelled distance.
pub fn integrate(position: &mut Vec2, travel: &mut f64, u: Vec2, dt: f64) {
    *position += u * dt;
    *travel += u.norm() * dt;
}

/// ζ = Σ_j a_j / Σ_j b_j from each region's (∫φ^j, ∫φ̂^j), and the per-region ratios a_j / b_j
/// (0 where b_j = 0). Every ζ of the project is computed here.
pub fn zeta(parts: &[(f64, f64)]) -> (f64, Vec<f64>) {
    let mut num = 0.0;
    let mut den = 0.0;
    let mut per = Vec::with_capacity(parts.len());
    for &(a, b) in parts {
        num += a;
        den += b;
        per.push(if b > 0.0 { a / b } else { 0.0 });
    }
    (if den > 0.0 { num / den } else { 0.0 }, per)
}

/// Smallest pairwise distance, every pair examined (∞ for fewer than two robots).
pub fn min_pairwise_distance(pos: &[Vec2]) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..pos.len() {
        for j in i + 1..pos.len() {
            best = best.min((pos[i] - pos[j]).norm());
        }
    }
    best
}

/// Uniform-grid neighbour lookup: `near(p)` lists every point within `cell` of p (and some
/// farther), in ascending index order.
struct SpatialHash {
    cell: f64,
    map: HashMap<(i64, i64), Vec<usize>>,
}

impl SpatialHash {
    fn new(points: &[Vec2], cell: f64) -> SpatialHash {
        let cell = if cell > 0.0 { cell } else { 1.0 };
        let mut map: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (i, p) in points.iter().enumerate() {
            map.entry(((p.x / cell).floor() as i64, (p.y / cell).floor() as i64)).or_default().push(i);
        }
        SpatialHash { cell, map }
    }

    fn near(&self, p: Vec2) -> Vec<usize> {
        let (cx, cy) = ((p.x / self.cell).floor() as i64, (p.y / self.cell).floor() as i64);
        let mut out = Vec::new();
        for dy in -1..=1 {
            for dx in -1..=1 {
                if let Some(v) = self.map.get(&(cx + dx, cy + dy)) {
                    out.extend_from_slice(v);
                }
            }
        }
        out.sort_unstable();
        out
    }
}
