//! The allocator's input: the scenario selection (`--config --scenario --regions --start`),
//! layer 1 run on it, and the region-assignment messages that carry it to the other nodes.

use crate::assignment::assignment_messages;
use crate::cli::ScenarioArgs;
use crate::conv::StepClock;
use crate::error::NodeError;
use coverage_core::config::Config;
use coverage_core::coverage::ControllerParams;
use coverage_core::experiment::{allocate_start, controller_params, layer1_plan, prepare, PreparedScenario};
use coverage_core::geom::Vec2;
use coverage_core::layer1::Layer1Plan;
use coverage_core::world::Assignment;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use std::path::Path;

/// What the scenario selection resolves to without running layer 1: the config, the team size,
/// ℓ, the start and the step clock. Cheap (no K-means); enough for a controller.
#[derive(Clone, Debug)]
pub struct Selection {
    pub config: Config,
    pub scenario: String,
    /// Team size n.
    pub robots: usize,
    /// ℓ.
    pub regions: usize,
    pub start: usize,
    pub clock: StepClock,
}

impl Selection {
    /// Checks the selection against the config: scenario exists, 1 ≤ ℓ ≤ n, start in range,
    /// dt a whole number of nanoseconds.
    pub fn new(config: Config, scenario: &str, regions: Option<usize>, start: usize) -> Result<Selection, NodeError> {
        let Some(sc) = config.scenario(scenario) else {
            let names: Vec<&str> = config.scenarios.iter().map(|s| s.name.as_str()).collect();
            return Err(NodeError::Plan(format!(
                "--scenario {scenario}: no such scenario (the config has: {})",
                names.join(", ")
            )));
        };
        let robots = config.robot_sets.get(&sc.robots).map_or(0, |r| r.radii_m.len());
        if start >= config.start_count() {
            return Err(NodeError::Plan(format!(
                "--start {start}: the config has {} base sets (0-based)",
                config.start_count()
            )));
        }
        let l = match regions {
            Some(l) => l,
            None => {
                let (l, auto) = coverage_core::auto_l::resolve(&config, scenario, start)
                    .map_err(|e| NodeError::Plan(format!("allocation.regions: auto: {e}")))?;
                if let Some(a) = auto {
                    log::info!(
                        "allocation.regions: auto chose ℓ = {l} (cost {:?})",
                        a.curve.iter().map(|c| (c.regions, (c.cost * 1000.0).round() / 1000.0)).collect::<Vec<_>>()
                    );
                }
                l
            }
        };
        if l < 1 || l > robots {
            return Err(NodeError::Plan(format!("--regions {l}: must be between 1 and the team size {robots}")));
        }
        let clock = StepClock::new(config.simulation.dt_s).map_err(|e| NodeError::Plan(e.to_string()))?;
        Ok(Selection { scenario: scenario.to_owned(), robots, regions: l, start, clock, config })
    }

    /// Loads and validates the config file, then checks the selection.
    pub fn load(args: &ScenarioArgs) -> Result<Selection, NodeError> {
        let config = load_config(&args.config)?;
        Selection::new(config, &args.scenario, args.regions, args.start)
    }

    pub fn controller_params(&self) -> ControllerParams {
        controller_params(&self.config)
    }

    pub fn dt_s(&self) -> f64 {
        self.config.simulation.dt_s
    }

    /// Runs layer 1's partition (K-means, hulls, density models) for this ℓ.
    pub fn prepare(&self) -> Result<Plan, NodeError> {
        let prepared =
            prepare(&self.config, &self.scenario, &[self.regions]).map_err(|e| NodeError::Plan(e.to_string()))?;
        Ok(Plan { selection: self.clone(), prepared })
    }
}

/// Reads and validates a config file (errors name the file and the field).
pub fn load_config(path: &Path) -> Result<Config, NodeError> {
    Config::load(path).map_err(|e| NodeError::Plan(e.to_string()))
}

/// The selection with layer 1's partition prepared.
pub struct Plan {
    pub selection: Selection,
    pub prepared: PreparedScenario,
}

impl Plan {
    /// Bases and the M-ACO allocation of the selected start (deterministic: same in every node).
    pub fn allocate(&self) -> (Vec<Vec2>, Assignment) {
        let s = &self.selection;
        allocate_start(&s.config, &self.prepared, s.regions, s.start)
    }

    pub fn l(&self) -> usize {
        self.selection.regions
    }

    /// Layer 1 of the selected start, as every other node learns it.
    pub fn layer1(&self) -> Layer1Plan {
        let s = &self.selection;
        layer1_plan(&s.config, &self.prepared, s.regions, s.start)
    }

    /// The ℓ region-assignment messages (1-based region and robot ids), region order.
    pub fn region_assignments(&self, stamp: Time) -> Vec<RegionAssignment> {
        assignment_messages(&self.layer1(), stamp)
    }
}
