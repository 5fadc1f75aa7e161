//! Modified ant colony optimisation (Section IV-B, eqs 2–4) and an exhaustive optimum.
//! OWNER: layer-1 helper.

use crate::geom::Vec2;
use crate::ConfigError;
use serde::{Deserialize, Serialize};

/// Table 2's M-ACO parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MacoParams {
    pub ants: usize,
    pub iterations: usize,
    pub initial_pheromone: f64,
    pub pheromone_strength: f64,
    pub evaporation: f64,
    pub alpha: f64,
    pub beta: f64,
    pub seed: u64,
}

impl MacoParams {
    /// The paper's Table 2 values (N=10, M=1000, τ0=P=1, ρ=0.2, α=β=1).
    pub fn paper(seed: u64) -> Self {
        MacoParams {
            ants: 10,
            iterations: 1000,
            initial_pheromone: 1.0,
            pheromone_strength: 1.0,
            evaporation: 0.2,
            alpha: 1.0,
            beta: 1.0,
            seed,
        }
    }
    pub fn validate(&self, _prefix: &str) -> Result<(), ConfigError> {
        todo!()
    }
}

/// The inputs of allocation.
#[derive(Clone, Debug, PartialEq)]
pub struct AllocationProblem {
    pub region_areas: Vec<f64>,
    pub region_centroids: Vec<Vec2>,
    pub robot_bases: Vec<Vec2>,
    /// A(B_i) = π R_i².
    pub robot_areas: Vec<f64>,
}

/// An allocation: `region_of_robot[i]` ∈ 0..ℓ, every region used at least once.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Allocation {
    pub region_of_robot: Vec<usize>,
    /// ε of this allocation.
    pub efficiency: f64,
}

/// ε (efficiency factor) of a complete allocation.
pub fn efficiency(_problem: &AllocationProblem, _region_of_robot: &[usize]) -> f64 {
    todo!()
}

/// M-ACO best tour by ε.
pub fn maco(_problem: &AllocationProblem, _params: &MacoParams) -> Allocation {
    todo!()
}

/// The exact maximum of ε over all allocations with every region non-empty (n ≤ 8), else None.
pub fn exhaustive_optimum(_problem: &AllocationProblem) -> Option<Allocation> {
    todo!()
}
