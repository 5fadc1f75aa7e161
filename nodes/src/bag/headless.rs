//! A bag of a headless run (`swarm experiment --bags`): the messages the nodes would send, built
//! with the nodes' own builders from the headless `World` at every step, in the bag order of a
//! lockstep run over DDS (`/clock` every `clock_every` steps, `/diagnostics` and the density
//! grids on sim time at their rates, as swarm_sim and the density servers send them in a
//! recorded lockstep run).

use super::sim_time::{SimTimeDiagnostics, SimView};
use super::sorter::{Flush, Sorted, Sorter};
use super::writer::{BagError, BagSummary, BagWriter, CHUNK_BYTES};
use super::{every_steps, recorded, Rec, Schedule};
use crate::conv::{pose_array, pose_stamped, region_status, twist_stamped, StepClock};
use crate::viz;
use coverage_core::config::Config;
use coverage_core::experiment::{layer1_plan, PreparedScenario, RunId, RunObserver, RunTap};
use coverage_core::geom::Vec2;
use coverage_core::steps::StepPlan;
use coverage_core::world::{min_pairwise_distance, World};
use coverage_msgs::builtin_interfaces::Time;
use ros2_client::dds::rustdds::{no_key::SerializerAdapter, CDRSerializerAdapter};
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;

/// The rates of the sim-time topics.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadlessBagOptions {
    pub dir: PathBuf,
    /// `/clock` every this many steps (swarm_sim's `--clock-every`).
    pub clock_every: u64,
    /// swarm_sim's `diagnostics_rate_hz`, as sim time; 0: no `/diagnostics`.
    pub diagnostics_rate_hz: f64,
    /// The density servers' `grid_rate_hz`, as sim time; 0: no grids.
    pub grid_rate_hz: f64,
    pub chunk_bytes: u64,
}

impl HeadlessBagOptions {
    /// The defaults of the nodes.
    pub fn new(dir: PathBuf) -> HeadlessBagOptions {
        HeadlessBagOptions {
            dir,
            clock_every: 1,
            diagnostics_rate_hz: 2.0,
            grid_rate_hz: 2.0,
            chunk_bytes: CHUNK_BYTES,
        }
    }
}

/// `swarm experiment --bags`: one bag per run, `DIR/NAME` with NAME = `SCENARIO_lL_sS` (ℓ, start
/// 0-based) and `_pP` (the sweep point, 0-based) when the experiment sweeps.
pub struct BagTap {
    /// The options of every bag; `dir` is the directory the bags go in.
    pub options: HeadlessBagOptions,
    /// The run length when it overrides the config's (`--duration-s`).
    pub duration_s: Option<f64>,
    /// The experiment's sweep points (1: no sweep).
    pub points: usize,
}

impl BagTap {
    /// The directory of run `id`'s bag.
    pub fn bag_dir(&self, id: RunId, scenario: &str) -> PathBuf {
        let point = if self.points > 1 { format!("_p{}", id.point) } else { String::new() };
        self.options.dir.join(format!("{scenario}_l{}_s{}{point}", id.regions, id.start))
    }
}

impl RunTap for BagTap {
    type Observer = HeadlessBag;
    type Error = BagError;

    fn open(&self, id: RunId, config: &Config, sc: &PreparedScenario) -> Result<HeadlessBag, BagError> {
        let dir = self.bag_dir(id, &sc.name);
        // A bag left by an interrupted run of this experiment: the run is run again.
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|source| BagError::Io { path: dir.clone(), source })?;
        }
        let opts = HeadlessBagOptions { dir, ..self.options.clone() };
        let duration_s = self.duration_s.unwrap_or(config.simulation.duration_s);
        HeadlessBag::create(config, sc, id.regions, id.start, duration_s, &opts)
    }

    fn close(&self, _: RunId, bag: HeadlessBag) -> Result<(), BagError> {
        bag.finish().map(|_| ())
    }
}

/// A message that does not serialize as CDR.
#[derive(Debug, thiserror::Error)]
#[error("CDR: {0}")]
pub struct CdrError(pub ros2_client::dds::rustdds::cdr_encoding::Error);

/// The CDR payload of a message, as ros2-client serializes it (no encapsulation header).
pub fn cdr<M: Serialize>(m: &M) -> Result<Vec<u8>, CdrError> {
    CDRSerializerAdapter::<M>::to_bytes(m).map(|b| b.to_vec()).map_err(CdrError)
}

/// Writes a bag from a headless run it observes.
pub struct HeadlessBag {
    writer: Option<BagWriter>,
    sorter: Sorter,
    index: HashMap<Rec, usize>,
    clock: StepClock,
    schedule: Schedule,
    grid_every: Option<u64>,
    grid_factor: Vec<u32>,
    diag: SimTimeDiagnostics,
    pending_assignments: Vec<Vec<u8>>,
    speeds: Vec<f64>,
    zeta_parts: Vec<(f64, f64)>,
    min_d: f64,
    too_close: u64,
    outside: u64,
    collision_m: f64,
    field: coverage_core::geom::Field,
    error: Option<BagError>,
}

impl HeadlessBag {
    /// A bag for the run of (`sc`, ℓ = `l`, `start`) of `duration_s`.
    pub fn create(
        config: &Config,
        sc: &PreparedScenario,
        l: usize,
        start: usize,
        duration_s: f64,
        opts: &HeadlessBagOptions,
    ) -> Result<HeadlessBag, BagError> {
        let plan = layer1_plan(config, sc, l, start);
        let n = plan.robots();
        let dt = plan.dt_s;
        let clock =
            StepClock::new(dt).map_err(|e| BagError::Mcap { path: opts.dir.clone(), message: e.to_string() })?;
        let recs = recorded(n, l, false);
        let schedule = Schedule {
            robots: n,
            regions: l,
            steps: StepPlan::new(duration_s, dt, plan.record_every).steps,
            clock_every: opts.clock_every.max(1),
            status_every: plan.record_every.max(1),
            diagnostics_every: every_steps(opts.diagnostics_rate_hz, dt),
            battery_every: None,
        };
        let writer = BagWriter::create(&opts.dir, recs.iter().map(|r| r.info(l)).collect(), opts.chunk_bytes)?;
        let grid_factor = sc.partitions[&l]
            .models
            .iter()
            .map(|m| viz::grid_factor(m.geom.nx, m.geom.ny, viz::SAMPLE_LIMIT_BYTES))
            .collect();
        let bad = |e: CdrError| BagError::Mcap { path: opts.dir.clone(), message: e.to_string() };
        let pending_assignments = crate::assignment::assignment_messages(&plan, Time::ZERO)
            .iter()
            .map(cdr)
            .collect::<Result<Vec<_>, _>>()
            .map_err(bad)?;
        Ok(HeadlessBag {
            index: recs.iter().enumerate().map(|(i, r)| (*r, i)).collect(),
            sorter: Sorter::new(Flush::Schedule(schedule), recs),
            writer: Some(writer),
            clock,
            schedule,
            grid_every: every_steps(opts.grid_rate_hz, dt),
            grid_factor,
            diag: SimTimeDiagnostics::default(),
            pending_assignments,
            speeds: vec![0.0; n],
            zeta_parts: vec![(0.0, 0.0); l],
            min_d: f64::INFINITY,
            too_close: 0,
            outside: 0,
            collision_m: plan.control.cbf.collision_distance_m,
            field: plan.field,
            error: None,
        })
    }

    fn emit(&mut self, out: Vec<Sorted>) {
        let Some(w) = self.writer.as_mut() else { return };
        for m in out {
            let topic = self.index[&m.rec];
            if let Err(e) = w.write(topic, self.clock.stamp(m.step).to_nanos() as u64, &m.payload) {
                self.error.get_or_insert(e);
                self.writer = None;
                return;
            }
        }
    }

    fn push<M: Serialize>(&mut self, rec: Rec, k: u64, m: &M) {
        if self.error.is_some() {
            return;
        }
        match cdr(m) {
            Ok(p) => {
                let out = self.sorter.push(rec, Some(k), p);
                self.emit(out);
            }
            Err(e) => {
                let path = self.writer.as_ref().map(|w| w.dir().to_owned()).unwrap_or_default();
                self.error.get_or_insert(BagError::Mcap { path, message: e.to_string() });
            }
        }
    }

    /// Ends the bag (after the run).
    pub fn finish(mut self) -> Result<BagSummary, BagError> {
        let rest = self.sorter.drain();
        self.emit(rest);
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.writer.take().expect("no error: the writer is open").finish()
    }

    fn safety(&mut self, pos: &[Vec2]) {
        let d = min_pairwise_distance(pos);
        self.min_d = self.min_d.min(d);
        self.too_close += u64::from(d < self.collision_m);
        let f = &self.field;
        self.outside +=
            u64::from(pos.iter().any(|p| !(p.x >= f.min.x && p.x <= f.max.x && p.y >= f.min.y && p.y <= f.max.y)));
    }
}

impl RunObserver for HeadlessBag {
    fn state(&mut self, w: &World) {
        let k = w.step_index();
        let stamp = self.clock.stamp(k);
        if k == 0 {
            for a in std::mem::take(&mut self.pending_assignments) {
                let out = self.sorter.push(Rec::Assignments, Some(0), a);
                self.emit(out);
            }
        }
        let pos = w.positions().to_vec();
        self.safety(&pos);
        self.push(Rec::Poses, k, &pose_array(&pos, stamp));
        if self.schedule.expects(Rec::Clock, k) {
            self.push(Rec::Clock, k, &coverage_msgs::rosgraph_msgs::Clock { clock: stamp });
        }
        for (i, p) in pos.iter().enumerate() {
            self.push(Rec::Pose(i), k, &pose_stamped(*p, stamp));
        }
        if self.schedule.expects(Rec::Status(0), k) {
            for (j, d) in w.densities().iter().enumerate() {
                self.zeta_parts[j] = d.coverage_integrals();
                self.push(Rec::Status(j), k, &region_status(d, j, k, stamp));
            }
        }
        if self.schedule.expects(Rec::Diagnostics, k) {
            let final_qp = (k == self.schedule.steps).then(|| w.cbf_stats());
            let view = SimView {
                step: k,
                dt_s: self.clock.dt_ns as f64 * 1e-9,
                positions: &pos,
                speeds_mps: self.speeds.clone(),
                clamped: vec![0; pos.len()],
                cmd_timeouts: vec![0; pos.len()],
                zeta_parts: &self.zeta_parts,
                min_distance_m: self.min_d,
                too_close_steps: self.too_close,
                outside_field_steps: self.outside,
                counters: [0; 6],
                qp: final_qp,
            };
            let a = self.diag.build(&view, stamp);
            self.push(Rec::Diagnostics, k, &a);
        }
    }

    fn stepped(&mut self, w: &World) {
        let k = w.step_index() - 1;
        let stamp = self.clock.stamp(k);
        let us: Vec<Vec2> = w.last_outputs().iter().map(|o| o.cbf.u).collect();
        for (i, u) in us.iter().enumerate() {
            self.speeds[i] = u.norm();
            self.push(Rec::Cmd(i), k, &twist_stamped(*u, stamp));
        }
        if self.grid_every.is_some_and(|e| (k + 1).is_multiple_of(e)) {
            let next = self.clock.stamp(k + 1);
            for j in 0..w.densities().len() {
                let g = viz::density_grid(&w.densities()[j], next, self.grid_factor[j]);
                self.push(Rec::Grid(j), k + 1, &g);
            }
        }
    }
}
