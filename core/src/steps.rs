//! The headless step loop, with one step count and one sampling rule for every run: the
//! experiment ([`crate::experiment::run_one`]), the adaptive experiments
//! ([`crate::adaptive::run_adaptive_holes`]), the Fig. 8 example ([`crate::fig8::fig8_example`]),
//! and the count and rule swarm_sim's core records by.

use crate::config::SimulationConfig;
use crate::world::World;

/// The steps of a run and the states it records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepPlan {
    /// round(duration / dt) ([`crate::config::step_count`]).
    pub steps: u64,
    /// Record the state after every this many steps (≥ 1).
    pub record_every: u64,
}

impl StepPlan {
    /// A run of `duration_s` on steps of `dt_s`, recording every `record_every` steps.
    pub fn new(duration_s: f64, dt_s: f64, record_every: u64) -> StepPlan {
        StepPlan { steps: crate::config::step_count(duration_s, dt_s), record_every: record_every.max(1) }
    }

    /// A run of `duration_s` with the config's step and record interval.
    pub fn of(sim: &SimulationConfig, duration_s: f64) -> StepPlan {
        StepPlan::new(duration_s, sim.dt_s, sim.record_every())
    }

    /// Whether the state after step `k` (0: the initial state) is recorded: every
    /// `record_every` steps, and the last.
    pub fn records(&self, k: u64) -> bool {
        k.is_multiple_of(self.record_every) || k == self.steps
    }
}

/// What a headless run does around the world's steps.
pub trait Stepper {
    /// Before step `k` (1 ..= steps), at time (k − 1)·dt.
    fn before(&mut self, _w: &mut World, _k: u64) {}
    /// After step `k`.
    fn after(&mut self, _w: &mut World, _k: u64) {}
    /// The state after step `k` (0: the initial state), when the plan records it.
    fn record(&mut self, w: &World, k: u64);
}

/// Records the initial state, then takes `plan.steps` steps: before, step, after, and the
/// record when [`StepPlan::records`] says so.
pub fn run_steps(w: &mut World, plan: StepPlan, s: &mut impl Stepper) {
    s.record(w, 0);
    for k in 1..=plan.steps {
        s.before(w, k);
        w.step();
        s.after(w, k);
        if plan.records(k) {
            s.record(w, k);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_count_rounds_and_the_last_state_is_always_recorded() {
        // 1.03 s of 0.02 s steps: 51.5 → 52 steps; every 5 steps and the 52nd.
        let p = StepPlan::new(1.03, 0.02, 5);
        assert_eq!(p.steps, 52);
        let recorded: Vec<u64> = (0..=p.steps).filter(|&k| p.records(k)).collect();
        assert_eq!(recorded, vec![0, 5, 10, 15, 20, 25, 30, 35, 40, 45, 50, 52]);
        // Every 0 steps is every step.
        assert_eq!(StepPlan::new(0.1, 0.02, 0).record_every, 1);
        // The paper's run: 120 s, dt = 0.02 s, a record every 0.1 s.
        let sim = SimulationConfig { dt_s: 0.02, duration_s: 120.0, record_interval_s: 0.1 };
        assert_eq!(StepPlan::of(&sim, 120.0), StepPlan { steps: 6000, record_every: 5 });
    }
}
