//! Adaptive layer 1: online re-allocation when robots are lost, join or return.
//!
//! The paper allocates once, before deployment (Section VII names it as a limit). Here the
//! allocator keeps layer 1 running:
//!
//! - [`Liveness`] turns "robot i was heard at time t" (a controller status, or in the headless
//!   runner every step of a flying robot) into membership with hysteresis: a member is *lost*
//!   once it has been silent for more than `lost_after_s`; a non-member *joins* (or returns)
//!   once it has been heard without a silence longer than `lost_after_s` for `rejoin_after_s`.
//! - [`Reallocator`] re-runs layer 1 on the members when membership changes, at most once per
//!   `min_interval_s` (a change that comes sooner waits, so a flapping robot cannot make the
//!   allocation thrash): with n' members and the configured ℓ, the partition has
//!   ℓ' = min(ℓ, n') regions (K-means with the same seed; ℓ' < ℓ merges regions), and M-ACO
//!   (eqs 2–4, same parameters and seed) allocates the members from their **current
//!   positions** instead of their bases. Each new plan has the next version.
//! - [`carry_states`] keeps φ across a change of partition: a raster cell of a new region takes
//!   the old φ/φ̂ ratio of the same lattice cell times its new φ̂ (the fraction of importance
//!   not yet restored), and φ̂ where no old region covered it. When the partition is unchanged,
//!   the density states are kept as they are.
//!
//! - [`Reallocator::retarget`] replaces the targeted grids at run time (a new map): K-means on
//!   the new grids with the same seed and ℓ' = min(ℓ, members, m'), M-ACO of the current
//!   members from their current positions, the next version. [`carry_states_fresh`] carries φ
//!   over, except on squares that were not targeted before, which start at φ̂ as a fresh
//!   region's would.
//!
//! Robots that are not members have [`UNASSIGNED`] as their region in the plan.

use crate::density::{DensityModel, DensityState};
use crate::geom::{Field, GridCell, Vec2};
use crate::layer1::Layer1Plan;
use crate::maco::{maco, MacoParams};
use crate::region::Region;
use crate::steps::{run_steps, StepPlan, Stepper};
use crate::world::{allocation_problem, density_models, partition, World};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

pub use crate::config::adaptive::{AdaptiveConfig, ReallocationConfig};

/// The region of a robot that is not in the allocation (lost, or not yet rejoined).
pub const UNASSIGNED: usize = usize::MAX;

/// Membership with hysteresis (see the module docs). Times are seconds on any one clock.
#[derive(Clone, Debug)]
pub struct Liveness {
    cfg: ReallocationConfig,
    last_heard: Vec<Option<f64>>,
    /// Start of the current streak of being heard (gaps ≤ `lost_after_s`).
    streak_since: Vec<Option<f64>>,
    member: Vec<bool>,
    /// When any robot was first heard: the swarm runs from then on.
    first_any: Option<f64>,
}

impl Liveness {
    /// `n` robots, all members, none heard yet. A member never heard is lost `lost_after_s`
    /// after the first robot was heard (so robots that start late are not lost, but one that
    /// never comes is).
    pub fn new(n: usize, cfg: &ReallocationConfig) -> Liveness {
        Liveness {
            cfg: cfg.clone(),
            last_heard: vec![None; n],
            streak_since: vec![None; n],
            member: vec![true; n],
            first_any: None,
        }
    }

    pub fn members(&self) -> &[bool] {
        &self.member
    }

    /// Robot `i` was heard at `t` (out-of-range robots and non-finite times are ignored).
    pub fn heard(&mut self, i: usize, t: f64) {
        if i >= self.member.len() || !t.is_finite() {
            return;
        }
        self.first_any.get_or_insert(t);
        let fresh = match self.last_heard[i] {
            Some(l) => t - l > self.cfg.lost_after_s,
            None => true,
        };
        if fresh || self.streak_since[i].is_none() {
            self.streak_since[i] = Some(t);
        }
        if self.last_heard[i].is_none_or(|l| t > l) {
            self.last_heard[i] = Some(t);
        }
    }

    /// Robot `i` says it leaves (flying home to charge): not a member from now on, at once.
    /// It rejoins like a returning robot, once heard again for `rejoin_after_s`.
    pub fn leave(&mut self, i: usize) {
        if i < self.member.len() {
            self.member[i] = false;
            self.streak_since[i] = None;
            self.last_heard[i] = None;
        }
    }

    /// Membership at `t`; true when it changed.
    pub fn update(&mut self, t: f64) -> bool {
        let mut changed = false;
        for i in 0..self.member.len() {
            // Never heard: silent once the swarm has run for lost_after_s.
            let silent = self.last_heard[i].or(self.first_any).is_some_and(|l| t - l > self.cfg.lost_after_s);
            if self.member[i] && silent {
                self.member[i] = false;
                self.streak_since[i] = None;
                changed = true;
            } else if !self.member[i] && !silent {
                if self.streak_since[i].is_some_and(|s| t - s >= self.cfg.rejoin_after_s) {
                    self.member[i] = true;
                    changed = true;
                }
            } else if silent {
                self.streak_since[i] = None;
            }
        }
        changed
    }
}

/// One partition of the targeted grids: regions and their density models.
#[derive(Clone, Debug)]
pub struct PartitionModels {
    pub regions: Vec<Region>,
    pub models: Vec<Arc<DensityModel>>,
}

/// What layer 1 needs to run again, online.
#[derive(Clone, Debug)]
pub struct Layer1Inputs {
    pub field: Field,
    pub targets: Vec<GridCell>,
    pub kmeans_seed: u64,
    pub maco: MacoParams,
    /// The configured ℓ.
    pub regions: usize,
}

/// Re-runs layer 1 on the members (see the module docs).
#[derive(Clone, Debug)]
pub struct Reallocator {
    inputs: Layer1Inputs,
    partitions: BTreeMap<usize, PartitionModels>,
    plan: Layer1Plan,
    liveness: Liveness,
    cfg: ReallocationConfig,
    last_change_s: f64,
    /// Membership the current plan was made for.
    planned_for: Vec<bool>,
}

impl Reallocator {
    /// From the plan made before deployment (version 1) and its partition, at time `t0`.
    pub fn new(
        inputs: Layer1Inputs,
        plan: Layer1Plan,
        models: Vec<Arc<DensityModel>>,
        cfg: &ReallocationConfig,
        t0: f64,
    ) -> Reallocator {
        let n = plan.robots();
        let mut partitions = BTreeMap::new();
        partitions.insert(plan.l(), PartitionModels { regions: plan.regions.clone(), models });
        Reallocator {
            inputs,
            partitions,
            plan,
            liveness: Liveness::new(n, cfg),
            cfg: cfg.clone(),
            last_change_s: t0,
            planned_for: vec![true; n],
        }
    }

    pub fn plan(&self) -> &Layer1Plan {
        &self.plan
    }

    pub fn liveness(&self) -> &Liveness {
        &self.liveness
    }

    /// The regions and density models of the current plan's partition.
    pub fn current_partition(&self) -> &PartitionModels {
        &self.partitions[&self.plan.l()]
    }

    pub fn heard(&mut self, i: usize, t: f64) {
        self.liveness.heard(i, t);
    }

    /// Robot `i` leaves to charge ([`Liveness::leave`]); the next [`Reallocator::poll`] after
    /// `min_interval_s` re-allocates without it.
    pub fn leave(&mut self, i: usize) {
        self.liveness.leave(i);
    }

    /// At time `t` with the robots at `positions`: a new plan when membership differs from
    /// the current plan's and `min_interval_s` has passed since the last change; None otherwise
    /// (also when no robot is left: the last plan stays).
    pub fn poll(&mut self, t: f64, positions: &[Vec2]) -> Option<&Layer1Plan> {
        self.liveness.update(t);
        let members = self.liveness.members().to_vec();
        if members == self.planned_for || t - self.last_change_s < self.cfg.min_interval_s {
            return None;
        }
        let n_live = members.iter().filter(|&&m| m).count();
        if n_live == 0 || positions.len() != members.len() {
            return None;
        }
        let l = self.inputs.regions.min(n_live).min(self.inputs.targets.len()).max(1);
        let pm = self.partition(l).clone();
        let next = reallocate(&self.plan, &pm.regions, &members, positions, &self.inputs.maco);
        self.plan = next;
        self.planned_for = members;
        self.last_change_s = t;
        Some(&self.plan)
    }

    /// The targeted grids of the current plan: the scenario's order until the first
    /// [`Reallocator::retarget`], then map order (row by row from the field's lower-left grid,
    /// as [`normalise_targets`] orders them).
    pub fn targets(&self) -> &[GridCell] {
        &self.inputs.targets
    }

    /// Replaces the targeted grids at time `t` with the robots at `positions`: re-clusters
    /// (K-means, the config's seed, ℓ' = min(ℓ, members of the current plan, m')), allocates the
    /// current plan's members by M-ACO from `positions`, and makes the next version. A bad set
    /// (empty, outside the field, a grid twice) or a position count that is not n is an error
    /// and changes nothing. Returns the new plan and the squares that were not targeted before
    /// (they start at φ̂: pass them to [`carry_states_fresh`]).
    pub fn retarget(
        &mut self,
        t: f64,
        targets: &[GridCell],
        positions: &[Vec2],
    ) -> Result<(&Layer1Plan, BTreeSet<GridCell>), TargetsError> {
        let targets = normalise_targets(&self.inputs.field, targets)?;
        let members = self.planned_for.clone();
        if positions.len() != members.len() {
            return Err(TargetsError::Positions { got: positions.len(), n: members.len() });
        }
        let n_live = members.iter().filter(|&&m| m).count();
        if n_live == 0 {
            return Err(TargetsError::NoRobot);
        }
        let old: BTreeSet<GridCell> = self.inputs.targets.iter().copied().collect();
        let fresh: BTreeSet<GridCell> = targets.iter().filter(|g| !old.contains(g)).copied().collect();
        let field = self.inputs.field;
        self.plan.targets = targets.iter().map(|&g| field.cell_centre(g)).collect();
        self.inputs.targets = targets;
        self.partitions.clear();
        let l = self.inputs.regions.min(n_live).min(self.inputs.targets.len()).max(1);
        let pm = self.partition(l).clone();
        self.plan = reallocate(&self.plan, &pm.regions, &members, positions, &self.inputs.maco);
        self.last_change_s = t;
        Ok((&self.plan, fresh))
    }

    /// The partition with `l` regions (built once, then cached).
    pub fn partition(&mut self, l: usize) -> &PartitionModels {
        let inp = &self.inputs;
        let (dens, dt) = (self.plan.density.clone(), self.plan.dt_s);
        self.partitions.entry(l).or_insert_with(|| {
            let p = partition(&inp.field, &inp.targets, l, inp.kmeans_seed);
            let models = density_models(&inp.field, &inp.targets, &p.regions, &dens, dt);
            PartitionModels { regions: p.regions, models }
        })
    }
}

/// The next version of `plan`: `regions` (its partition), the members allocated by M-ACO from
/// their `positions`, every other robot [`UNASSIGNED`]. Bases stay the robots' bases.
pub fn reallocate(
    plan: &Layer1Plan,
    regions: &[Region],
    members: &[bool],
    positions: &[Vec2],
    maco_params: &MacoParams,
) -> Layer1Plan {
    let idx: Vec<usize> = (0..members.len()).filter(|&i| members[i]).collect();
    let pos: Vec<Vec2> = idx.iter().map(|&i| positions[i]).collect();
    let radii: Vec<f64> = idx.iter().map(|&i| plan.radii[i]).collect();
    let problem = allocation_problem(regions, &pos, &radii);
    let a = maco(&problem, maco_params);
    let mut region_of_robot = vec![UNASSIGNED; plan.robots()];
    for (k, &i) in idx.iter().enumerate() {
        region_of_robot[i] = a.region_of_robot.get(k).copied().unwrap_or(UNASSIGNED);
    }
    Layer1Plan {
        version: plan.version.saturating_add(1),
        regions: regions.to_vec(),
        region_of_robot,
        efficiency_maco: a.efficiency,
        efficiency_optimum: None,
        ..plan.clone()
    }
}

/// Why a set of targeted grids is refused (it changes nothing).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TargetsError {
    #[error("no targeted grid")]
    NoGrid,
    #[error("grid ({ix}, {iy}) is outside the field's {nx} × {ny} grids")]
    Outside { ix: i32, iy: i32, nx: i32, ny: i32 },
    #[error("grid ({ix}, {iy}) is given twice")]
    Twice { ix: i32, iy: i32 },
    #[error("{got} positions for {n} robots")]
    Positions { got: usize, n: usize },
    #[error("no robot is in the allocation")]
    NoRobot,
}

/// A replacement set of targeted grids checked and put in map order (row by row from the
/// field's lower-left grid): at least one grid, every grid inside the field, none twice.
pub fn normalise_targets(field: &Field, targets: &[GridCell]) -> Result<Vec<GridCell>, TargetsError> {
    if targets.is_empty() {
        return Err(TargetsError::NoGrid);
    }
    if let Some(g) = targets.iter().find(|g| !field.contains_cell(**g)) {
        let (nx, ny) = field.grid_dims();
        return Err(TargetsError::Outside { ix: g.ix, iy: g.iy, nx, ny });
    }
    let mut v = targets.to_vec();
    v.sort_by_key(|g| (g.iy, g.ix));
    if let Some(w) = v.windows(2).find(|w| w[0] == w[1]) {
        return Err(TargetsError::Twice { ix: w[0].ix, iy: w[0].iy });
    }
    Ok(v)
}

/// φ of every new region from the old states (see the module docs); `field_min` is the
/// rasters' common lattice origin, `step` the current step.
pub fn carry_states(
    old: &[DensityState],
    new_models: &[Arc<DensityModel>],
    field_min: Vec2,
    step: u64,
) -> Vec<DensityState> {
    carry(old, new_models, field_min, step, |_, _| false)
}

/// [`carry_states`] after a change of the targeted grids: raster cells inside a square of
/// `fresh` (targeted now, not before) start at φ̂ as in a fresh region; every other cell is
/// carried over as by [`carry_states`].
pub fn carry_states_fresh(
    old: &[DensityState],
    new_models: &[Arc<DensityModel>],
    field: &Field,
    step: u64,
    fresh: &BTreeSet<GridCell>,
) -> Vec<DensityState> {
    if fresh.is_empty() {
        return carry_states(old, new_models, field.min, step);
    }
    let Some(res) = new_models.first().map(|m| m.geom.res) else { return Vec::new() };
    let per = (field.grid_size / res).round().max(1.0) as i64;
    carry(old, new_models, field.min, step, |gx, gy| {
        fresh.contains(&GridCell { ix: gx.div_euclid(per) as i32, iy: gy.div_euclid(per) as i32 })
    })
}

/// The carry of [`carry_states`]; `is_fresh(gx, gy)` on the field lattice's cell indices says
/// which cells start at φ̂ whatever the old states hold.
fn carry(
    old: &[DensityState],
    new_models: &[Arc<DensityModel>],
    field_min: Vec2,
    step: u64,
    is_fresh: impl Fn(i64, i64) -> bool,
) -> Vec<DensityState> {
    new_models
        .iter()
        .map(|m| {
            let g = m.geom;
            let lattice = |o: [f64; 2]| {
                (((o[0] - field_min.x) / g.res).round() as i64, ((o[1] - field_min.y) / g.res).round() as i64)
            };
            let (ox, oy) = lattice(g.origin);
            let mut values = m.phi_hat.clone();
            for iy in 0..g.ny {
                for ix in 0..g.nx {
                    let c = g.index(ix, iy);
                    if m.phi_hat[c] <= 0.0 {
                        continue;
                    }
                    let (gx, gy) = (ox + i64::from(ix), oy + i64::from(iy));
                    if is_fresh(gx, gy) {
                        continue;
                    }
                    for s in old {
                        let og = s.model().geom;
                        let (px, py) = lattice(og.origin);
                        let (lx, ly) = (gx - px, gy - py);
                        if lx < 0 || ly < 0 || lx >= i64::from(og.nx) || ly >= i64::from(og.ny) {
                            continue;
                        }
                        let oc = og.index(lx as i32, ly as i32);
                        let h = s.model().phi_hat[oc];
                        if h > 0.0 {
                            values[c] = m.phi_hat[c] * (s.value(oc) / h).clamp(0.0, 1.0);
                            break;
                        }
                    }
                }
            }
            DensityState::with_values(m.clone(), &values, step)
        })
        .collect()
}

/// What happens to a robot in a headless adaptive run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    /// Stops at once (no sensing, no motion, no status); it is not an obstacle any more.
    Lost,
    /// Is back at its base and reports again.
    Returned,
}

/// At `t_s`, robot `robot` (0-based) is lost or returns.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotEvent {
    pub t_s: f64,
    pub robot: usize,
    pub kind: EventKind,
}

/// One headless run with robot events.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveRun {
    pub scenario: String,
    pub regions: usize,
    pub start: usize,
    pub reallocation: bool,
    /// ζ every record interval from t = 0.
    pub t_s: Vec<f64>,
    pub zeta: Vec<f64>,
    /// Each re-allocation: (time, plan version, ℓ of its partition, members).
    pub plans: Vec<(f64, u32, usize, usize)>,
    /// The members (0-based robots) of each plan of `plans`.
    pub plan_robots: Vec<Vec<usize>>,
    pub travel_m: Vec<f64>,
    pub min_distance_m: f64,
    /// Each robot's battery record (empty with batteries off).
    pub battery: Vec<crate::battery::BatteryStats>,
}

/// At `t_s` the targeted grids become `targets` (a new map).
#[derive(Clone, Debug, PartialEq)]
pub struct HolesChange {
    pub t_s: f64,
    pub targets: Vec<GridCell>,
    /// The allocator takes the map ([`Reallocator::retarget`]); false: the robots keep the plan
    /// made before deployment, and ζ from `t_s` on is that of the new grids, measured on the
    /// partition the allocator would have made, with every flying robot's sensing set counted.
    pub replace: bool,
}

/// A headless run of `duration_s` with `events`; with `reallocation` the allocator re-runs
/// layer 1 as in the DDS system (every flying robot is heard every step), else the plan made
/// before deployment stays (a returned robot resumes its first region from its base).
pub fn run_adaptive(
    config: &crate::config::Config,
    sc: &crate::experiment::PreparedScenario,
    l: usize,
    start: usize,
    duration_s: f64,
    events: &[RobotEvent],
    reallocation: bool,
) -> AdaptiveRun {
    run_adaptive_holes(config, sc, l, start, duration_s, events, reallocation, None)
}

/// [`run_adaptive`] with the targeted grids replaced once (`holes`). A replacement set that
/// [`normalise_targets`] refuses changes nothing (check it first).
#[allow(clippy::too_many_arguments)]
pub fn run_adaptive_holes(
    config: &crate::config::Config,
    sc: &crate::experiment::PreparedScenario,
    l: usize,
    start: usize,
    duration_s: f64,
    events: &[RobotEvent],
    reallocation: bool,
    holes: Option<&HolesChange>,
) -> AdaptiveRun {
    use crate::experiment::{allocate_start, build_world, plan_of};
    let (bases, a) = allocate_start(config, sc, l, start);
    let mut w = build_world(config, sc, l, &bases, &a);
    let plan = plan_of(config, sc, l, start, bases.clone(), &a);
    let n = bases.len();
    let cfg = &config.adaptive.reallocation;
    let inputs = Layer1Inputs {
        field: config.field(),
        targets: sc.targets.clone(),
        kmeans_seed: config.allocation.kmeans_seed,
        maco: config.allocation.maco.clone(),
        regions: l,
    };
    let re = Reallocator::new(inputs, plan, sc.partitions[&l].models.clone(), cfg, 0.0);
    // Batteries (off: nothing below touches them, the run is today's).
    let bmodel = config.adaptive.battery.enabled.then(|| config.battery_model());
    let batt: Vec<crate::battery::RobotBattery> = match &bmodel {
        Some(m) => (0..n).map(|i| crate::battery::RobotBattery::new(m, i, n)).collect(),
        None => Vec::new(),
    };
    let mut s = AdaptiveSteps {
        dt: config.simulation.dt_s,
        field: config.field(),
        radii: sc.radii.clone(),
        bases,
        events,
        done: vec![false; events.len()],
        alive: vec![true; n],
        reallocation,
        re,
        bmodel,
        batt,
        holes,
        holes_done: holes.is_none(),
        observer: None,
        before: None,
        run: AdaptiveRun {
            scenario: sc.name.clone(),
            regions: l,
            start,
            reallocation,
            t_s: Vec::new(),
            zeta: Vec::new(),
            plans: Vec::new(),
            plan_robots: Vec::new(),
            travel_m: Vec::new(),
            min_distance_m: f64::INFINITY,
            battery: Vec::new(),
        },
    };
    run_steps(&mut w, StepPlan::of(&config.simulation, duration_s), &mut s);
    let mut run = s.run;
    run.battery = s.batt.into_iter().map(|b| b.stats).collect();
    run.travel_m = w.travel().to_vec();
    run.min_distance_m = w.min_distance();
    run
}

/// What [`run_adaptive_holes`] does around each step: the map change, the robot events, the
/// batteries and the allocator before it; the observer's φ and the batteries' drain after it.
struct AdaptiveSteps<'a> {
    dt: f64,
    field: Field,
    radii: Vec<f64>,
    bases: Vec<Vec2>,
    events: &'a [RobotEvent],
    done: Vec<bool>,
    alive: Vec<bool>,
    reallocation: bool,
    re: Reallocator,
    bmodel: Option<crate::battery::BatteryModel>,
    batt: Vec<crate::battery::RobotBattery>,
    holes: Option<&'a HolesChange>,
    holes_done: bool,
    /// Without the replacement: φ of the new grids, sensed by every flying robot.
    observer: Option<Vec<DensityState>>,
    /// The positions before the step (for the observer).
    before: Option<Vec<Vec2>>,
    run: AdaptiveRun,
}

impl Stepper for AdaptiveSteps<'_> {
    fn record(&mut self, w: &World, _: u64) {
        self.run.t_s.push(w.time_s());
        self.run.zeta.push(match &self.observer {
            Some(o) => crate::world::zeta(&o.iter().map(|d| d.coverage_integrals()).collect::<Vec<_>>()).0,
            None => w.coverage_ratio().0,
        });
    }

    fn before(&mut self, w: &mut World, k: u64) {
        let (n, t) = (self.bases.len(), (k - 1) as f64 * self.dt);
        let (bases, run, reallocation) = (&self.bases, &mut self.run, self.reallocation);
        if let Some(h) = self.holes.filter(|h| !self.holes_done && h.t_s <= t + 1e-9) {
            self.holes_done = true;
            let pos = w.positions().to_vec();
            let mut target = if h.replace { None } else { Some(self.re.clone()) };
            let r = target.as_mut().unwrap_or(&mut self.re);
            if let Ok((p, fresh)) = r.retarget(t, &h.targets, &pos) {
                let p = p.clone();
                let models = r.current_partition().models.clone();
                let states = carry_states_fresh(w.densities(), &models, &self.field, w.step_index(), &fresh);
                if h.replace {
                    let tasks: Vec<Option<crate::coverage::RobotTask>> =
                        (0..n).map(|i| (p.region_of_robot[i] != UNASSIGNED).then(|| p.robot_task(i))).collect();
                    let members = tasks.iter().filter(|t| t.is_some()).count();
                    run.plans.push((t, p.version, p.l(), members));
                    run.plan_robots.push((0..n).filter(|&i| tasks[i].is_some()).collect());
                    w.reassign(tasks, states);
                } else {
                    self.observer = Some(states);
                }
            }
        }
        for (e, d) in self.events.iter().zip(self.done.iter_mut()) {
            if !*d && e.t_s <= t + 1e-9 && e.robot < n {
                *d = true;
                match e.kind {
                    EventKind::Lost => {
                        self.alive[e.robot] = false;
                        w.set_active(e.robot, false, None);
                    }
                    EventKind::Returned => {
                        self.alive[e.robot] = true;
                        // Static: back to its first region at once; adaptive: waits at its base
                        // until the allocator takes it in.
                        w.set_active(e.robot, !reallocation, Some(bases[e.robot]));
                    }
                }
            }
        }
        if let Some(m) = &self.bmodel {
            use crate::battery::{Mode, Transition};
            for i in (0..n).filter(|&i| self.alive[i]) {
                let d = (w.positions()[i] - bases[i]).norm();
                match self.batt[i].before_step(m, t, d) {
                    Some(Transition::GoHome) => {
                        w.set_homing(i, Some(bases[i]));
                        self.re.leave(i);
                    }
                    // Without re-allocation a charged robot resumes its region at once.
                    Some(Transition::Charged) if !reallocation => {
                        self.batt[i].take_off();
                        w.set_active(i, true, None);
                    }
                    _ => {}
                }
                // With re-allocation a charged robot waits landed until a plan holds it.
                if reallocation
                    && self.batt[i].mode() == Mode::Ready
                    && self.re.liveness().members()[i]
                    && self.re.plan().region_of_robot[i] != UNASSIGNED
                {
                    self.batt[i].take_off();
                    w.set_active(i, true, None);
                }
            }
        }
        if reallocation {
            for (i, &on) in self.alive.iter().enumerate() {
                // A robot flying home or charging is silent (it left); a charged one reports.
                let away = self.batt.get(i).is_some_and(|b| {
                    matches!(b.mode(), crate::battery::Mode::Returning | crate::battery::Mode::Charging)
                });
                if on && !away {
                    self.re.heard(i, t);
                }
            }
            let pos = w.positions().to_vec();
            let old_l = self.re.plan().l();
            if let Some(p) = self.re.poll(t, &pos) {
                let p = p.clone();
                let tasks: Vec<Option<crate::coverage::RobotTask>> =
                    (0..n).map(|i| (p.region_of_robot[i] != UNASSIGNED).then(|| p.robot_task(i))).collect();
                let states = if p.l() == old_l {
                    w.densities().to_vec()
                } else {
                    let models = self.re.current_partition().models.clone();
                    carry_states(w.densities(), &models, self.field.min, w.step_index())
                };
                let members = tasks.iter().filter(|t| t.is_some()).count();
                run.plans.push((t, p.version, p.l(), members));
                run.plan_robots.push((0..n).filter(|&i| tasks[i].is_some()).collect());
                for (i, task) in tasks.iter().enumerate() {
                    if task.is_some() {
                        if let Some(b) = self.batt.get_mut(i) {
                            b.take_off();
                        }
                    }
                }
                w.reassign(tasks, states);
            }
        }
        self.before = self.observer.as_ref().map(|_| w.positions().to_vec());
    }

    fn after(&mut self, w: &mut World, k: u64) {
        let n = self.bases.len();
        if let (Some(obs), Some(pos)) = (self.observer.as_mut(), self.before.take()) {
            let team: Vec<(usize, f64)> = (0..n).filter(|&i| w.active()[i]).map(|i| (i, self.radii[i])).collect();
            for d in obs.iter_mut() {
                crate::world::step_region(d, &team, &pos, &[]);
            }
        }
        if let Some(m) = &self.bmodel {
            let t_end = k as f64 * self.dt;
            for i in 0..n {
                if !(self.alive[i] && w.active()[i]) {
                    continue;
                }
                let u = w.last_outputs()[i].cbf.u;
                let d = (w.positions()[i] - self.bases[i]).norm();
                if self.batt[i].after_step(m, t_end, u, d) == Some(crate::battery::Transition::Landed) {
                    w.set_homing(i, None);
                    w.set_active(i, false, Some(self.bases[i]));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ReallocationConfig {
        ReallocationConfig { enabled: true, lost_after_s: 3.0, rejoin_after_s: 5.0, min_interval_s: 2.0 }
    }

    #[test]
    fn a_silent_member_is_lost_after_the_documented_time_only() {
        let mut l = Liveness::new(2, &cfg());
        for k in 0..=30 {
            let t = k as f64 * 0.1;
            l.heard(0, t);
        }
        assert!(!l.update(3.0), "robot 1 silent for exactly 3 s is still a member");
        assert_eq!(l.members(), &[true, true]);
        assert!(l.update(3.01));
        assert_eq!(l.members(), &[true, false]);
    }

    #[test]
    fn rejoining_needs_a_steady_streak_so_flapping_does_not_count() {
        let mut l = Liveness::new(1, &cfg());
        assert!(!l.update(100.0), "nobody heard yet: nobody lost");
        l.heard(0, 0.0);
        l.update(4.0);
        assert_eq!(l.members(), &[false]);
        // Heard every 0.5 s from t = 10: a member once the streak is 5 s long.
        for k in 0..=9 {
            let t = 10.0 + 0.5 * k as f64;
            l.heard(0, t);
            l.update(t);
        }
        assert_eq!(l.members(), &[false], "4.5 s of streak");
        l.heard(0, 15.0);
        assert!(l.update(15.0));
        assert_eq!(l.members(), &[true]);
        // A robot heard for 1 s, then silent for 4 s, again and again, never rejoins.
        let mut f = Liveness::new(1, &cfg());
        f.heard(0, 0.0);
        f.update(4.0);
        for cycle in 0..10 {
            let t0 = 10.0 + 5.0 * cycle as f64;
            for k in 0..=10 {
                f.heard(0, t0 + 0.1 * k as f64);
                f.update(t0 + 0.1 * k as f64);
            }
            f.update(t0 + 4.9);
            assert_eq!(f.members(), &[false], "cycle {cycle}");
        }
    }

    #[test]
    fn a_robot_that_leaves_is_out_at_once_and_rejoins_after_a_steady_streak() {
        let mut l = Liveness::new(2, &cfg());
        for k in 0..=10 {
            l.heard(0, k as f64 * 0.1);
            l.heard(1, k as f64 * 0.1);
        }
        assert!(!l.update(1.0));
        l.leave(1);
        assert_eq!(l.members(), &[true, false], "out at once, no lost_after_s wait");
        assert!(!l.update(1.0), "already out");
        // Charged: heard again from t = 50; back once heard for rejoin_after_s (5 s).
        for k in 0..=49 {
            let t = 50.0 + 0.1 * k as f64;
            l.heard(0, t);
            l.heard(1, t);
            l.update(t);
        }
        assert_eq!(l.members(), &[true, false], "4.9 s of streak");
        l.heard(0, 55.0);
        l.heard(1, 55.0);
        assert!(l.update(55.0));
        assert_eq!(l.members(), &[true, true]);
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut c = cfg();
        c.lost_after_s = 0.0;
        assert_eq!(c.validate("adaptive.reallocation").unwrap_err().field, "adaptive.reallocation.lost_after_s");
        let mut c = cfg();
        c.min_interval_s = f64::NAN;
        assert_eq!(c.validate("adaptive.reallocation").unwrap_err().field, "adaptive.reallocation.min_interval_s");
        let mut c = cfg();
        c.rejoin_after_s = 1e9;
        assert_eq!(c.validate("adaptive.reallocation").unwrap_err().field, "adaptive.reallocation.rejoin_after_s");
    }
}
