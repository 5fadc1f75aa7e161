//! The density server's logic without I/O: assignment and poses in, patches and statuses out.
//!
//! On its region's assignment it builds φ̂ (eq 5) from the assignment alone. On `/swarm/poses`
//! of step k it cuts each of its robots' patch of φ(·, k) (robots in id order, each carrying
//! every robot's position of step k), at the record-interval steps the region status with
//! ζ^j's integrals of φ(·, k), then applies eq (6) with the sensing sets at p(k) through
//! [`step_region`], the density step the headless `World` takes.
//!
//! Steps are judged by a [`StepWindow`]: a replay of the step just processed re-sends the
//! cached outputs; a gap within the window is caught up with the last known sensing sets; a
//! sample out of the window is dropped; a consistent run elsewhere (a late join, a restarted
//! simulator) is followed by a re-synchronisation (forward: unsensed recovery in O(1); back:
//! φ starts again from φ̂).

use crate::assignment::{clock_of, density_model_of, field_of};
use crate::conv::{id_of, index_of, patch_msg, positions, vec2, StepClock, FRAME};
use crate::refusal::Refusal;
use crate::window::{StepWindow, Verdict};
use coverage_core::adaptive::carry_states_fresh;
use coverage_core::density::{DensityState, Patch, RasterGeom};
use coverage_core::geom::GridCell;
use coverage_core::geom::Vec2;
use coverage_core::world::step_region;
use coverage_msgs::coverage_swarm_msgs::{DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::geometry_msgs::PoseArray;
use std::collections::BTreeSet;
use std::sync::Arc;

/// Largest patch sample the server sends without warning (Fast DDS loses ~1 MB samples).
pub const PATCH_LIMIT_BYTES: usize = 64 * 1024;

/// Counters of one server run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DensityOutcome {
    /// Steps of eq (6) applied for a received step.
    pub steps: u64,
    pub replays: u64,
    pub stale_dropped: u64,
    /// Malformed samples dropped (poses, assignments: undecodable or invalid).
    pub malformed: u64,
    /// Extra updates made to catch up a gap (real-time mode).
    pub caught_up: u64,
    /// Samples out of the step window, dropped.
    pub out_of_window: u64,
    /// Re-synchronisations to another run's step.
    pub resyncs: u64,
    /// Density grids published.
    pub grids: u64,
}

/// One received sample of the density server.
pub enum DensityInput {
    Assignment(Box<RegionAssignment>),
    Poses(PoseArray),
}

/// The read-only parameters a served assignment sets: the plan's and the raster cell.
pub fn learned(a: &RegionAssignment) -> Vec<(&'static str, ros2_client::ParameterValue)> {
    let mut v = crate::params::plan_values(a).to_vec();
    v.push(("resolution_m", ros2_client::ParameterValue::Double(a.resolution_m)));
    v
}

/// What one step of poses produced, for the shell to publish.
#[derive(Clone, Debug, PartialEq)]
pub struct StepOutput {
    pub step: u64,
    /// (robot id, patch) in id order.
    pub patches: Vec<(u32, DensityPatch)>,
    pub status: Option<RegionStatus>,
    /// A re-send of the step just processed.
    pub replay: bool,
}

/// The region being served.
struct Served {
    /// 0-based region index.
    j: usize,
    n: usize,
    clock: StepClock,
    record_every: u64,
    /// √2·u_max·dt: one step of the fastest travel the actuator box allows.
    margin_m: f64,
    /// (core index, R_i) in id order.
    robots: Vec<(usize, f64)>,
    state: DensityState,
    assignment: RegionAssignment,
}

/// The density server of region J without I/O.
pub struct DensityCore {
    /// Region J, 1-based.
    region: u32,
    window: StepWindow,
    served: Option<Served>,
    pending: Option<PoseArray>,
    last_pos: Option<Vec<Vec2>>,
    cache: Option<StepOutput>,
    warned_size: bool,
    /// The plan version that retired this server (fewer regions than its index).
    retired: Option<u32>,
    pub counters: DensityOutcome,
}

/// Whether `b` is a later version of `a`'s run: the same scenario, start, team, field, step and
/// model (the partition, the allocation and the targeted grids — a new map — may change).
fn same_run(a: &RegionAssignment, b: &RegionAssignment) -> bool {
    let key = |x: &RegionAssignment| {
        (
            x.scenario.clone(),
            x.start,
            x.robot_count,
            [x.field_min.x, x.field_min.y, x.field_max.x, x.field_max.y, x.grid_size_m, x.dt_s].map(f64::to_bits),
            [
                x.density_floor,
                x.density_gain,
                x.density_sigma_m,
                x.sensing_rate_per_s,
                x.recovery_rate_per_s,
                x.resolution_m,
            ]
            .map(f64::to_bits),
        )
    };
    key(a) == key(b)
}

impl DensityCore {
    pub fn new(region: u32, window: StepWindow) -> DensityCore {
        DensityCore {
            region,
            window,
            served: None,
            pending: None,
            last_pos: None,
            cache: None,
            warned_size: false,
            retired: None,
            counters: DensityOutcome::default(),
        }
    }

    /// Region J (1-based).
    pub fn region(&self) -> u32 {
        self.region
    }

    /// φ now, once serving.
    pub fn state(&self) -> Option<&DensityState> {
        self.served.as_ref().map(|s| &s.state)
    }

    /// The raster geometry, once serving.
    pub fn geom(&self) -> Option<RasterGeom> {
        self.served.as_ref().map(|s| s.state.model().geom)
    }

    /// The step clock, once serving.
    pub fn clock(&self) -> Option<StepClock> {
        self.served.as_ref().map(|s| s.clock)
    }

    /// The accepted assignment, once serving.
    pub fn assignment(&self) -> Option<&RegionAssignment> {
        self.served.as_ref().map(|s| &s.assignment)
    }

    /// A validated assignment sample. Ok(Some(robot ids)) when it is this region's and the server
    /// starts serving it (the shell creates their patch publishers); Ok(None) when it is another
    /// region's or the one already served; Err for one this server cannot serve.
    pub fn on_assignment(&mut self, a: &RegionAssignment) -> Result<Option<Vec<u32>>, Refusal> {
        if let Some(s) = &self.served {
            if a.plan_version <= s.assignment.plan_version {
                return Ok(None);
            }
            // A newer version (adaptive re-allocation) of the same plan only.
            if !same_run(&s.assignment, a) {
                return Err(Refusal::OtherRun(a.plan_version));
            }
            if a.region_count < self.region {
                log::info!(
                    "region {}: plan version {} has {} regions: this server retires",
                    self.region,
                    a.plan_version,
                    a.region_count
                );
                self.retired = Some(a.plan_version);
                self.served = None;
                self.cache = None;
                return Ok(None);
            }
            if a.region_index != self.region {
                return Ok(None);
            }
        } else if self.retired.is_some_and(|v| a.plan_version <= v) || a.region_index != self.region {
            return Ok(None);
        }
        let clock = clock_of(a)?;
        let n = a.robot_count as usize;
        let robots: Vec<(usize, f64)> = a
            .robot_ids
            .iter()
            .zip(&a.robot_radii_m)
            .filter_map(|(&id, &r)| index_of(id).filter(|&i| i < n).map(|i| (i, r)))
            .collect();
        if robots.len() != a.robot_ids.len() || robots.windows(2).any(|w| w[0].0 >= w[1].0) {
            return Err(Refusal::RobotIds { region: a.region_index, ids: a.robot_ids.clone(), n });
        }
        let margin_m = std::f64::consts::SQRT_2 * a.max_speed_mps * a.dt_s;
        let state = match self.served.take() {
            // Same region geometry: φ is kept as it is.
            Some(old) if old.assignment.grid_indices == a.grid_indices && old.assignment.hull == a.hull => old.state,
            // A new partition: φ carried over where this server's old region covered it, except
            // on squares its old region did not target (a new map's new squares start at φ̂).
            Some(old) => {
                let model = Arc::new(density_model_of(a));
                let step = old.state.step_index();
                let f = field_of(a);
                let squares = |x: &RegionAssignment| -> BTreeSet<GridCell> {
                    x.grid_centres.iter().map(|c| f.cell_of(vec2(c))).collect()
                };
                let before = squares(&old.assignment);
                let fresh: BTreeSet<GridCell> = squares(a).into_iter().filter(|g| !before.contains(g)).collect();
                carry_states_fresh(std::slice::from_ref(&old.state), &[model], &f, step, &fresh).remove(0)
            }
            None => DensityState::new(Arc::new(density_model_of(a))),
        };
        if a.plan_version > 1 {
            log::info!("region {}: plan version {}: serving robots {:?}", self.region, a.plan_version, a.robot_ids);
        } else {
            log::info!("region {}: serving robots {:?}", self.region, a.robot_ids);
        }
        self.retired = None;
        self.cache = None;
        self.served = Some(Served {
            j: (self.region - 1) as usize,
            n,
            clock,
            record_every: u64::from(a.record_every_steps.max(1)),
            margin_m,
            robots,
            state,
            assignment: a.clone(),
        });
        Ok(Some(a.robot_ids.clone()))
    }

    /// Poses that arrived before the assignment, once it has (the latest only).
    pub fn take_pending(&mut self) -> Option<PoseArray> {
        if self.served.is_some() {
            self.pending.take()
        } else {
            None
        }
    }

    /// A validated `/swarm/poses` sample. Ok(None): nothing to send (waiting for the assignment,
    /// or a stale step). Err: dropped, with the kind and reason (the shell counts and logs it).
    pub fn on_poses(&mut self, p: PoseArray) -> Result<Option<StepOutput>, Refusal> {
        let Some(sv) = self.served.as_mut() else {
            self.pending = Some(p);
            return Ok(None);
        };
        if p.poses.len() != sv.n {
            return Err(Refusal::PoseCount { got: p.poses.len(), expected: sv.n });
        }
        if p.header.frame_id != FRAME {
            return Err(Refusal::Frame(p.header.frame_id.clone()));
        }
        let Some(k) = sv.clock.step(&p.header.stamp) else {
            return Err(Refusal::NotAStep(p.header.stamp));
        };
        let s = sv.state.step_index();
        let pos = positions(&p);
        match self.window.judge(s, k) {
            Verdict::Current => {}
            Verdict::Replay => {
                if let Some(c) = self.cache.as_ref().filter(|c| c.step == k) {
                    self.counters.replays += 1;
                    return Ok(Some(StepOutput { replay: true, ..c.clone() }));
                }
                if self.cache.is_some() || s != k + 1 {
                    return Ok(None);
                }
                // A new plan version came after step k was served (the cached answer went with
                // the old one): the re-sent step gets patches and status of the state as carried
                // into the new plan, so the robots it serves now hear from it before the run
                // moves on (a plan change during start-up would otherwise leave them waiting).
                let (patches, _, status) = step_outputs(sv, &p, k, &pos, &mut self.warned_size);
                self.counters.replays += 1;
                let out = StepOutput { step: k, patches, status, replay: true };
                self.cache = Some(out.clone());
                return Ok(Some(out));
            }
            Verdict::Stale => {
                self.counters.stale_dropped += 1;
                log::debug!("region {}: dropped poses of step {k} (state is at {s})", self.region);
                return Ok(None);
            }
            Verdict::OutOfWindow => {
                self.counters.out_of_window += 1;
                return Err(Refusal::OutOfWindow { step: k, own: s, ahead: self.window.ahead });
            }
            Verdict::Ahead(gap) => {
                let prev = self.last_pos.clone().unwrap_or_else(|| pos.clone());
                for _ in 0..gap {
                    step_region(&mut sv.state, &sv.robots, &prev, &[]);
                }
                self.counters.caught_up += gap;
                log::debug!("region {}: caught up {gap} steps to {k}", self.region);
            }
            Verdict::Resync(to) => {
                if to < s {
                    sv.state = DensityState::new(sv.state.model().clone());
                }
                let from = sv.state.step_index();
                if to > from && !sv.state.skip(to - from) {
                    self.counters.out_of_window += 1;
                    return Err(Refusal::BeyondRaster(to));
                }
                if s > 0 || to > 0 {
                    self.counters.resyncs += 1;
                    log::info!("region {}: following the run at step {to} (was at step {s})", self.region);
                }
                self.cache = None;
                self.last_pos = None;
            }
        }
        let (patches, core_patches, status) = step_outputs(sv, &p, k, &pos, &mut self.warned_size);
        let refs: Vec<&Patch> = core_patches.iter().collect();
        step_region(&mut sv.state, &sv.robots, &pos, &refs);
        self.counters.steps += 1;
        self.last_pos = Some(pos);
        let out = StepOutput { step: k, patches, status, replay: false };
        self.cache = Some(out.clone());
        Ok(Some(out))
    }
}

/// What step `k`'s poses `p` get from the served state: each robot's patch (as a message and as
/// the core's patch for the step's update) and, on record steps, the region status.
#[allow(clippy::type_complexity)]
fn step_outputs(
    sv: &Served,
    p: &PoseArray,
    k: u64,
    pos: &[Vec2],
    warned_size: &mut bool,
) -> (Vec<(u32, DensityPatch)>, Vec<Patch>, Option<RegionStatus>) {
    let stamp = p.header.stamp;
    let mut patches = Vec::with_capacity(sv.robots.len());
    let mut core_patches: Vec<Patch> = Vec::with_capacity(sv.robots.len());
    let geom = sv.state.model().geom;
    for &(i, r) in &sv.robots {
        let patch = sv.state.patch(pos[i], r + sv.margin_m);
        let mut m = patch_msg(&patch, &geom, k, stamp, i, sv.j);
        // Every robot's position of step k: the controller needs nothing else for the step.
        m.robot_positions = p.poses.iter().map(|q| q.position).collect();
        if !*warned_size && 120 + 8 * m.values.len() > PATCH_LIMIT_BYTES {
            *warned_size = true;
            log::warn!("robot {}: patch of {} cells exceeds {PATCH_LIMIT_BYTES} B", i + 1, m.values.len());
        }
        core_patches.push(patch);
        patches.push((id_of(i), m));
    }
    let status = k.is_multiple_of(sv.record_every).then(|| crate::conv::region_status(&sv.state, sv.j, k, stamp));
    (patches, core_patches, status)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assignment::assignment_messages;
    use crate::conv::pose_array;
    use crate::driver::Refused;
    use crate::inbox::DropKind;
    use coverage_core::config::Config;
    use coverage_core::experiment::build_world;
    use coverage_core::layer1::Layer1Plan;
    use coverage_msgs::builtin_interfaces::Time;

    fn setup() -> (Config, coverage_core::experiment::PreparedScenario, Layer1Plan) {
        crate::test_support::paper(3, 0)
    }

    fn serving(plan: &Layer1Plan, region: u32) -> DensityCore {
        let mut c = DensityCore::new(region, StepWindow::new(50, 5));
        for a in assignment_messages(plan, Time::ZERO) {
            c.on_assignment(&a).unwrap();
        }
        c
    }

    /// The three regions' servers after 50 steps with every robot at its base.
    fn warmed_up(plan: &Layer1Plan) -> (StepClock, Vec<DensityCore>) {
        let clock = StepClock::new(plan.dt_s).unwrap();
        let mut cores: Vec<DensityCore> = (1..=3).map(|j| serving(plan, j)).collect();
        for k in 0..50 {
            for c in &mut cores {
                c.on_poses(pose_array(&plan.bases, clock.stamp(k))).unwrap();
            }
        }
        (clock, cores)
    }

    #[test]
    fn steps_equal_the_headless_world() {
        let (config, sc, plan) = setup();
        let (bases, a) = coverage_core::experiment::allocate_start(&config, &sc, 3, 0);
        let mut w = build_world(&config, &sc, 3, &bases, &a);
        let mut cores: Vec<DensityCore> = (1..=3).map(|j| serving(&plan, j)).collect();
        let clock = StepClock::new(plan.dt_s).unwrap();
        for k in 0..60u64 {
            for c in &mut cores {
                let out = c.on_poses(pose_array(w.positions(), clock.stamp(k))).unwrap().unwrap();
                assert_eq!(out.step, k);
                assert_eq!(out.status.is_some(), k % plan.record_every == 0);
            }
            w.step();
            for (j, c) in cores.iter().enumerate() {
                assert_eq!(c.state().unwrap().snapshot(), w.densities()[j].snapshot(), "region {} step {k}", j + 1);
            }
        }
    }

    #[test]
    fn replays_stale_and_far_samples_are_bounded() {
        let (_, _, plan) = setup();
        let clock = StepClock::new(plan.dt_s).unwrap();
        let mut c = serving(&plan, 1);
        let at = |k: u64| pose_array(&plan.bases, clock.stamp(k));
        let first = c.on_poses(at(0)).unwrap().unwrap();
        let again = c.on_poses(at(0)).unwrap().unwrap();
        assert!(again.replay);
        assert_eq!(again.patches, first.patches);
        assert_eq!(c.on_poses(at(1)).unwrap().unwrap().step, 1);
        // A stamp thousands of steps ahead, and one ~1e9 s ahead: dropped at once.
        let before = c.state().unwrap().snapshot();
        assert_eq!(c.on_poses(at(5_000)).unwrap_err().kind(), DropKind::OutOfWindow);
        let far = pose_array(&plan.bases, Time::new(1_000_000_000, 0));
        assert_eq!(c.on_poses(far).unwrap_err().kind(), DropKind::OutOfWindow);
        assert_eq!(c.state().unwrap().step_index(), 2);
        assert_eq!(c.state().unwrap().snapshot(), before);
        // The real run goes on.
        assert_eq!(c.on_poses(at(2)).unwrap().unwrap().step, 2);
        assert_eq!(c.counters.out_of_window, 2);
        // A gap inside the window is caught up.
        assert_eq!(c.on_poses(at(10)).unwrap().unwrap().step, 10);
        assert_eq!(c.counters.caught_up, 7);
    }

    #[test]
    fn a_step_re_sent_after_a_new_plan_version_is_answered_for_the_new_plan() {
        let (_, _, plan) = setup();
        let clock = StepClock::new(plan.dt_s).unwrap();
        let mut c = serving(&plan, 1);
        let at = |k: u64| pose_array(&plan.bases, clock.stamp(k));
        let first = c.on_poses(at(0)).unwrap().unwrap();
        // Version 2 moves a robot into region 1 (from a region that keeps another one).
        let moved = (0..plan.robots())
            .find(|&i| plan.region_of_robot[i] != 0 && plan.robots_of(plan.region_of_robot[i]).len() > 1)
            .expect("a region with two robots");
        let mut v2 = plan.clone();
        v2.version = 2;
        v2.region_of_robot[moved] = 0;
        let ids = c.on_assignment(&assignment_messages(&v2, Time::ZERO)[0]).unwrap().unwrap();
        assert!(ids.contains(&(moved as u32 + 1)));
        // Step 0 re-sent (the simulator still starting): answered, with the new robot's patch.
        let again = c.on_poses(at(0)).unwrap().expect("the re-sent step is answered after the plan change");
        assert!(again.replay && again.step == 0);
        assert_eq!(again.patches.len(), first.patches.len() + 1);
        assert!(again.patches.iter().any(|(id, _)| *id == moved as u32 + 1));
        assert!(again.status.is_some());
        assert_eq!(c.state().unwrap().step_index(), 1, "a replay does not step φ");
        // And again: the same answer from the cache; the run goes on.
        assert_eq!(c.on_poses(at(0)).unwrap().unwrap().patches, again.patches);
        assert_eq!(c.on_poses(at(1)).unwrap().unwrap().step, 1);
    }

    #[test]
    fn a_restarted_simulator_is_followed_from_phi_hat() {
        let (_, _, plan) = setup();
        let clock = StepClock::new(plan.dt_s).unwrap();
        let mut c = serving(&plan, 2);
        let at = |k: u64| pose_array(&plan.bases, clock.stamp(k));
        for k in 0..100 {
            c.on_poses(at(k)).unwrap();
        }
        // Steps 0..4 of a new run: stale until the window follows them (5 in a row).
        for k in 0..4 {
            assert_eq!(c.on_poses(at(k)).unwrap(), None);
        }
        let out = c.on_poses(at(4)).unwrap().unwrap();
        assert_eq!(out.step, 4);
        assert_eq!(c.counters.resyncs, 1);
        // The same as a server that starts at step 4 of that run: φ from φ̂, unsensed to step 4.
        let mut fresh = serving(&plan, 2);
        let out2 = fresh.on_poses(at(4)).unwrap().unwrap();
        assert_eq!(out.patches, out2.patches);
        assert_eq!(c.state().unwrap().snapshot(), fresh.state().unwrap().snapshot());
    }

    #[test]
    fn poses_before_the_assignment_wait_and_wrong_ones_are_refused() {
        let (_, _, plan) = setup();
        let clock = StepClock::new(plan.dt_s).unwrap();
        let mut c = DensityCore::new(1, StepWindow::default());
        assert_eq!(c.on_poses(pose_array(&plan.bases, clock.stamp(0))).unwrap(), None);
        let msgs = assignment_messages(&plan, Time::ZERO);
        assert_eq!(c.on_assignment(&msgs[1]).unwrap(), None, "region 2's");
        assert_eq!(c.on_assignment(&msgs[0]).unwrap(), Some(msgs[0].robot_ids.clone()));
        let p = c.take_pending().unwrap();
        assert_eq!(c.on_poses(p).unwrap().unwrap().step, 0);
        let mut wrong = pose_array(&plan.bases, clock.stamp(1));
        wrong.header.frame_id = "map_of_mars".into();
        assert_eq!(c.on_poses(wrong).unwrap_err().kind(), DropKind::Invalid);
        let short = pose_array(&plan.bases[..2], clock.stamp(1));
        assert_eq!(c.on_poses(short).unwrap_err().kind(), DropKind::Invalid);
        let off = pose_array(&plan.bases, Time::new(0, 1));
        assert_eq!(c.on_poses(off).unwrap_err().kind(), DropKind::Invalid);
    }

    /// The next plan version of `plan` with the members `keep` (0-based), from the bases.
    fn next_version(
        config: &Config,
        sc: &coverage_core::experiment::PreparedScenario,
        plan: &Layer1Plan,
        keep: &[usize],
        l: usize,
    ) -> Layer1Plan {
        let members: Vec<bool> = (0..plan.robots()).map(|i| keep.contains(&i)).collect();
        let mut re = coverage_core::adaptive::Reallocator::new(
            coverage_core::adaptive::Layer1Inputs {
                field: config.field(),
                targets: sc.targets.clone(),
                kmeans_seed: config.allocation.kmeans_seed,
                maco: config.allocation.maco.clone(),
                regions: plan.l(),
            },
            plan.clone(),
            sc.partitions[&plan.l()].models.clone(),
            &config.adaptive.reallocation,
            0.0,
        );
        let regions = re.partition(l).regions.clone();
        coverage_core::adaptive::reallocate(plan, &regions, &members, &plan.bases, &config.allocation.maco)
    }

    #[test]
    fn a_newer_version_is_taken_with_phi_kept_merged_regions_carry_it_and_extra_servers_retire() {
        let (config, sc, plan) = setup();
        let (clock, mut cores) = warmed_up(&plan);
        let before: Vec<Vec<f64>> = cores.iter().map(|c| c.state().unwrap().snapshot()).collect();
        // Robot 1 (index 0) lost: same partition, φ kept bit for bit, robots re-allocated.
        let v2 = next_version(&config, &sc, &plan, &[1, 2, 3, 4, 5], 3);
        for m in assignment_messages(&v2, Time::ZERO) {
            for c in &mut cores {
                let got = c.on_assignment(&m).unwrap();
                if m.region_index == c.region() {
                    assert_eq!(got, Some(m.robot_ids.clone()));
                }
            }
        }
        for (j, c) in cores.iter().enumerate() {
            assert_eq!(c.assignment().unwrap().plan_version, 2);
            assert_eq!(c.state().unwrap().snapshot(), before[j], "region {}", j + 1);
            assert!(!c.assignment().unwrap().robot_ids.contains(&1));
        }
        // An older version again changes nothing.
        for m in assignment_messages(&plan, Time::ZERO) {
            assert_eq!(cores[0].on_assignment(&m).unwrap(), None);
        }
        // Another run's "newer version" is refused by reason.
        let mut fake = assignment_messages(&v2, Time::ZERO)[0].clone();
        fake.plan_version = 9;
        fake.scenario = "elsewhere".into();
        assert!(cores[0].on_assignment(&fake).unwrap_err().to_string().contains("differs"));
        // Two members left: ℓ' = 2. Server 3 retires; servers 1 and 2 carry φ to the merged regions.
        let mut v3 = next_version(&config, &sc, &plan, &[4, 5], 2);
        v3.version = 3;
        for m in assignment_messages(&v3, Time::ZERO) {
            for c in &mut cores {
                c.on_assignment(&m).unwrap();
            }
        }
        assert!(cores[2].state().is_none(), "server 3 retired");
        for c in &cores[..2] {
            let st = c.state().unwrap();
            assert_eq!(c.assignment().unwrap().plan_version, 3);
            assert_eq!(st.step_index(), 50);
            let (a, b) = st.coverage_integrals();
            assert!(a < b, "some sensed importance carried over: {a} < {b}");
        }
        assert_eq!(cores[2].on_poses(pose_array(&plan.bases, clock.stamp(50))).unwrap(), None);
        assert!(cores[0].on_poses(pose_array(&plan.bases, clock.stamp(50))).unwrap().is_some());
    }

    #[test]
    fn a_version_with_new_targets_is_taken_with_phi_carried_on_kept_squares_and_new_ones_fresh() {
        let (config, sc, plan) = setup();
        let (_, mut cores) = warmed_up(&plan);
        let squares = |a: &RegionAssignment| -> BTreeSet<GridCell> {
            a.grid_centres.iter().map(|p| plan.field.cell_of(vec2(p))).collect()
        };
        let before: Vec<(DensityState, BTreeSet<GridCell>)> =
            cores.iter().map(|c| (c.state().unwrap().clone(), squares(c.assignment().unwrap()))).collect();
        // A new map of another count than the 80 served: 30 of the old grids, 40 of the uniform set.
        let mut new: Vec<GridCell> = sc.targets.iter().step_by(3).take(30).copied().collect();
        new.extend(config.targets("uniform").unwrap().into_iter().filter(|g| !sc.targets.contains(g)).take(40));
        let mut re = coverage_core::adaptive::Reallocator::new(
            coverage_core::adaptive::Layer1Inputs {
                field: config.field(),
                targets: sc.targets.clone(),
                kmeans_seed: config.allocation.kmeans_seed,
                maco: config.allocation.maco.clone(),
                regions: 3,
            },
            plan.clone(),
            sc.partitions[&3].models.clone(),
            &config.adaptive.reallocation,
            0.0,
        );
        let (v2, _) = re.retarget(1.0, &new, &plan.bases).unwrap();
        let msgs = assignment_messages(v2, Time::ZERO);
        assert_eq!(msgs[0].target_count as usize, new.len());
        assert_ne!(new.len(), sc.targets.len());
        let (mut kept, mut fresh) = (0, 0);
        for (c, (old, old_squares)) in cores.iter_mut().zip(&before) {
            for m in &msgs {
                c.on_assignment(m).unwrap();
            }
            let a = c.assignment().unwrap();
            assert_eq!(a.plan_version, 2, "a version with another target set is taken");
            let st = c.state().unwrap();
            assert_eq!(st.step_index(), 50);
            let m = st.model();
            let new_squares = squares(a);
            for &cell in &m.target_cells {
                let i = cell as usize;
                let (ix, iy) = (i % m.geom.nx as usize, i / m.geom.nx as usize);
                let q = Vec2::new(m.geom.cx(ix as i32), m.geom.cy(iy as i32));
                let g = plan.field.cell_of(q);
                assert!(new_squares.contains(&g));
                if old_squares.contains(&g) {
                    // The same lattice cell of the old raster: the ratio φ/φ̂ is kept.
                    let og = old.model().geom;
                    let ox = ((q.x - og.origin[0]) / og.res).floor() as i32;
                    let oy = ((q.y - og.origin[1]) / og.res).floor() as i32;
                    let oc = og.index(ox, oy);
                    let want = m.phi_hat[i] * old.value(oc) / old.model().phi_hat[oc];
                    assert!((st.value(i) - want).abs() <= 1e-12, "kept square {g:?}");
                    kept += 1;
                } else {
                    assert_eq!(st.value(i), m.phi_hat[i], "new square {g:?} starts at φ̂");
                    fresh += 1;
                }
            }
        }
        assert!(kept > 0 && fresh > 0, "kept cells {kept}, fresh cells {fresh}");
    }

    #[test]
    fn a_served_assignment_teaches_the_plan_and_the_raster_cell() {
        let (_, _, plan) = setup();
        let a = assignment_messages(&plan, Time::ZERO).remove(0);
        let got = learned(&a);
        let plan_names: Vec<&str> = crate::params::plan_values(&a).iter().map(|(n, _)| *n).collect();
        let names: Vec<&str> = got.iter().map(|(n, _)| *n).collect();
        assert_eq!(names[..plan_names.len()], plan_names[..]);
        assert_eq!(got.last(), Some(&("resolution_m", ros2_client::ParameterValue::Double(a.resolution_m))));
    }
}
