//! Control-barrier-function QP per robot (Section V-B), solved with Clarabel. OWNER: CBF helper.

use crate::geom::Vec2;
use crate::ConfigError;
use serde::{Deserialize, Serialize};

/// CBF and actuator parameters (Table 2: D = 0.15 m, γ = 10, |u| ≤ 1 m/s per axis).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CbfParams {
    pub collision_distance_m: f64,
    pub barrier_gain: f64,
    pub max_speed_mps: f64,
}

impl CbfParams {
    pub fn validate(&self, _prefix: &str) -> Result<(), ConfigError> {
        todo!()
    }
}

/// How a command was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SolveKind {
    /// The box-clamped nominal satisfied every barrier row: it is the exact optimum, no solve.
    Clamped,
    /// Clarabel solved the QP.
    Solved,
    /// Clarabel failed or the problem was infeasible: the documented safe command was used.
    Fallback,
}

/// Result of filtering one command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CbfOutput {
    pub u: Vec2,
    pub kind: SolveKind,
    /// Barrier rows active at the solution (within tolerance).
    pub binding: usize,
}

/// min ‖u − u_nom‖² s.t. 2(p_i − p_j)ᵀu ≥ −γ(‖p_i − p_j‖² − D²) for each neighbour p_j, |u_x|,|u_y| ≤ u_max.
pub fn filter(_p_i: Vec2, _u_nom: Vec2, _neighbours: &[Vec2], _params: &CbfParams) -> CbfOutput {
    todo!()
}

/// Exact solution of the same QP by enumerating active sets in 2-D (tests, cross-checks).
pub fn solve_exact(_p_i: Vec2, _u_nom: Vec2, _neighbours: &[Vec2], _params: &CbfParams) -> Option<Vec2> {
    todo!()
}

/// Counters of the QP filter (placeholder until the CBF module lands).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CbfStats {
    pub solves: u64,
    pub fallbacks: u64,
}

impl CbfStats {
    pub fn record(&mut self, _o: &CbfOutput) {
        self.solves += 1;
    }
}
