//! What the unit tests of the node cores share: the paper scenario's layer 1.

use coverage_core::config::Config;
use coverage_core::experiment::{layer1_plan, prepare, PreparedScenario};
use coverage_core::layer1::Layer1Plan;
use std::path::PathBuf;

/// config/paper.yaml, the clustered heterogeneous scenario prepared for ℓ = `l`, and its plan for
/// start `start`.
pub fn paper(l: usize, start: usize) -> (Config, PreparedScenario, Layer1Plan) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/paper.yaml");
    let config = Config::load(&path).expect("config/paper.yaml");
    let sc = prepare(&config, "clustered-heterogeneous", &[l]).expect("the paper scenario");
    let plan = layer1_plan(&config, &sc, l, start);
    (config, sc, plan)
}

/// config/arena.yaml (the Crazyflie arena), its scenario prepared for its ℓ, and the plan of start 0.
pub fn arena() -> (Config, PreparedScenario, Layer1Plan) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/arena.yaml");
    let config = Config::load(&path).expect("config/arena.yaml");
    let l = config.allocation.regions;
    let sc = prepare(&config, "arena", &[l]).expect("the arena scenario");
    let plan = layer1_plan(&config, &sc, l, 0);
    (config, sc, plan)
}
