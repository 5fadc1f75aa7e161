//! When the density server sends `/region_J/density_grid` and how coarse, without I/O: at most
//! `grid_rate_hz` of the node's clock, or with `use_sim_time` after every round(1 / (rate · dt))-th
//! step (the same steps every run, so a bag of a lockstep run is reproducible); downsampled so one
//! grid stays under [`viz::SAMPLE_LIMIT_BYTES`].

use super::core::DensityCore;
use crate::time::Moment;
use crate::viz;
use coverage_core::density::RasterGeom;
use coverage_msgs::nav_msgs::OccupancyGrid;

/// The density grid's schedule and resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct GridSchedule {
    /// Grids per second at most (0: none).
    rate_hz: f64,
    /// On sim-time steps instead of the node's clock.
    on_steps: bool,
    next: Moment,
    /// Raster cells per grid cell along each axis.
    factor: u32,
}

impl GridSchedule {
    pub fn new(rate_hz: f64) -> GridSchedule {
        GridSchedule { rate_hz, on_steps: false, next: Moment::ZERO, factor: 1 }
    }

    /// Grids on sim-time steps (with `use_sim_time`) instead of the node's clock.
    pub fn on_steps(mut self, on: bool) -> GridSchedule {
        self.on_steps = on;
        self
    }

    /// A live new rate, in force at once.
    pub fn set_rate(&mut self, rate_hz: f64, now: Moment) {
        self.rate_hz = rate_hz;
        self.next = now;
    }

    /// Whether a grid is due after step `step` (steps of `dt_s`) at `now`; if so the next one is
    /// due a period later, whether or not this one is sent.
    pub fn take(&mut self, now: Moment, step: u64, dt_s: f64) -> bool {
        if self.rate_hz <= 0.0 {
            return false;
        }
        let due = if self.on_steps {
            crate::bag::every_steps(self.rate_hz, dt_s).is_some_and(|e| step.is_multiple_of(e))
        } else {
            now >= self.next
        };
        if due {
            self.next = now + crate::conv::period_from_hz(self.rate_hz);
        }
        due
    }

    /// The downsampling factor for the raster of the region `core` serves (after its
    /// assignment); when it is above 1, the line that says so (also logged).
    pub fn fit(&mut self, core: &DensityCore) -> Option<String> {
        let line = self.fit_raster(core.region(), &core.geom()?)?;
        log::info!("{line}");
        Some(line)
    }

    fn fit_raster(&mut self, region: u32, g: &RasterGeom) -> Option<String> {
        self.factor = viz::grid_factor(g.nx, g.ny, viz::SAMPLE_LIMIT_BYTES);
        (self.factor > 1).then(|| {
            format!(
                "region {region}: {}×{} raster: density grid downsampled by {} to stay under {} B",
                g.nx,
                g.ny,
                self.factor,
                viz::SAMPLE_LIMIT_BYTES
            )
        })
    }

    pub fn factor(&self) -> u32 {
        self.factor
    }

    /// After a step's output at `now` (`replay`: the re-send of the step just processed, not a
    /// new step): φ as the density grid, if one is due and `subscribed(topic)` says someone reads
    /// the region's `/region_J/density_grid` (counted in `core.counters.grids`).
    pub fn after_step(
        &mut self,
        core: &mut DensityCore,
        replay: bool,
        now: Moment,
        subscribed: impl FnOnce(&str) -> bool,
    ) -> Option<OccupancyGrid> {
        let step = core.state().map_or(0, |s| s.step_index());
        let dt = core.assignment().map_or(0.0, |a| a.dt_s);
        if replay || !self.take(now, step, dt) {
            return None;
        }
        let (state, clock) = (core.state()?, core.clock()?);
        if !subscribed(&crate::topics::density_grid(core.region() as usize)) {
            return None;
        }
        let grid = viz::density_grid(state, clock.stamp(state.step_index()), self.factor);
        core.counters.grids += 1;
        Some(grid)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn at(ms: u64) -> Moment {
        Moment::ZERO + Duration::from_millis(ms)
    }

    #[test]
    fn on_the_clock_a_grid_is_due_once_per_period_and_never_at_rate_zero() {
        let mut g = GridSchedule::new(2.0);
        assert!(g.take(at(0), 0, 0.02));
        assert!(!g.take(at(499), 1, 0.02));
        assert!(g.take(at(500), 2, 0.02));
        g.set_rate(0.0, at(600));
        assert!(!g.take(at(5000), 3, 0.02), "off");
        g.set_rate(10.0, at(6000));
        assert!(g.take(at(6000), 4, 0.02), "a new rate is in force at once");
        assert!(!g.take(at(6099), 5, 0.02) && g.take(at(6100), 6, 0.02));
    }

    #[test]
    fn on_steps_a_grid_follows_the_step_count_not_the_clock() {
        // 2 Hz at dt = 0.05 s: every 10th step.
        let mut g = GridSchedule::new(2.0).on_steps(true);
        let due: Vec<u64> = (0..=30).filter(|&k| g.take(at(0), k, 0.05)).collect();
        assert_eq!(due, [0, 10, 20, 30]);
        assert!(!g.take(at(0), 10, 0.0), "no step length yet");
    }

    #[test]
    fn a_large_raster_is_downsampled_and_says_so() {
        let geom = |n: i32| RasterGeom { origin: [0.0, 0.0], res: 0.1, nx: n, ny: n };
        let mut g = GridSchedule::new(2.0);
        assert_eq!(g.fit_raster(1, &geom(160)), None);
        assert_eq!(g.factor(), 1);
        let line = g.fit_raster(2, &geom(400)).expect("downsampled");
        assert_eq!(g.factor(), 2);
        assert_eq!(
            line,
            format!("region 2: 400×400 raster: density grid downsampled by 2 to stay under {} B", 64 * 1024)
        );
    }

    #[test]
    fn a_due_grid_after_a_new_step_is_built_only_while_subscribed() {
        use crate::conv::pose_array;
        use crate::window::StepWindow;
        let (_, _, plan) = crate::test_support::paper(3, 0);
        let mut core = DensityCore::new(1, StepWindow::new(50, 5));
        for a in crate::assignment::assignment_messages(&plan, Default::default()) {
            core.on_assignment(&a).unwrap();
        }
        let clock = core.clock().unwrap();
        let mut g = GridSchedule::new(2.0);
        assert_eq!(g.fit(&core), None, "the paper's rasters are small");
        assert_eq!(g.factor(), 1);
        let out = core.on_poses(pose_array(&plan.bases, clock.stamp(0))).unwrap().expect("step 0");
        assert!(!out.replay);
        assert!(g.after_step(&mut core, false, at(0), |_| false).is_none(), "no reader");
        assert_eq!(core.counters.grids, 0);
        core.on_poses(pose_array(&plan.bases, clock.stamp(1))).unwrap().expect("step 1");
        assert!(g.after_step(&mut core, false, at(100), |_| true).is_none(), "not due: 2 Hz");
        let grid = g.after_step(&mut core, false, at(500), |t| t == "/region_1/density_grid").expect("due and read");
        assert_eq!(grid.header.stamp, clock.stamp(core.state().unwrap().step_index()));
        assert_eq!(core.counters.grids, 1);
        assert!(g.after_step(&mut core, true, at(5000), |_| true).is_none(), "a replay");
        assert!(g.after_step(&mut core, false, at(5000), |_| true).is_some(), "due all along");
    }
}
