//! Control-barrier-function QP per robot (Section V-B), solved with Clarabel. OWNER: CBF helper.
//!
//! For robot i: minimise ‖u − u_nom‖² subject to 2(p_i − p_j)ᵀu ≥ −γ(‖p_i − p_j‖² − D²) for every
//! neighbour p_j the caller passes, and the box −u_max ≤ u_x, u_y ≤ u_max.
//!
//! Internally every constraint is a [`Row`] `aᵀu ≥ b` with ‖a‖ = 1, so a row's residual
//! `aᵀu − b` is the signed Euclidean distance (m/s) of u from the row's line, positive on the
//! feasible side. All tolerances below are in those units.

use crate::error::positive;
use crate::geom::Vec2;
use crate::ConfigError;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT};
use serde::{Deserialize, Serialize};

/// CBF and actuator parameters (Table 2: D = 0.15 m, γ = 10, |u| ≤ 1 m/s per axis).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CbfParams {
    pub collision_distance_m: f64,
    pub barrier_gain: f64,
    pub max_speed_mps: f64,
}

impl Default for CbfParams {
    /// Table 2 values.
    fn default() -> Self {
        CbfParams { collision_distance_m: 0.15, barrier_gain: 10.0, max_speed_mps: 1.0 }
    }
}

impl CbfParams {
    /// Every value must be finite and > 0; errors name `"{prefix}.<field>"`.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        positive(self.collision_distance_m, &format!("{prefix}.collision_distance_m"))?;
        positive(self.barrier_gain, &format!("{prefix}.barrier_gain"))?;
        positive(self.max_speed_mps, &format!("{prefix}.max_speed_mps"))
    }

    fn is_valid(&self) -> bool {
        self.validate("").is_ok()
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
    /// Clarabel iterations (0 when no solver ran).
    pub iterations: u32,
    /// `"Clamped"`, the Clarabel status name (`"Solved"`, `"AlmostSolved"`, `"PrimalInfeasible"`, …),
    /// or the reason for a fallback decided before/after the solver (`"NonFiniteInput"`,
    /// `"InvalidParams"`, `"CoincidentNeighbour"`, `"SetupError"`, `"NonFiniteSolution"`,
    /// `"VerificationFailed(<status>)"`).
    pub status: &'static str,
}

/// Fast path: the clamped nominal is accepted only if every barrier residual is ≥ this margin,
/// i.e. the rounding tolerance errs on the safe side (a clamp exactly on a line goes to Clarabel).
const FAST_PATH_MARGIN: f64 = 1e-12;
/// A Clarabel answer (after clamping to the box) is accepted only if no barrier row is violated
/// by more than this distance (m/s). Measured worst violation at `SOLVER_TOL`: 2e-12.
const VERIFY_TOL: f64 = 1e-8;
/// A barrier row counts as binding when |residual| ≤ this (m/s): far above the residual of an
/// active row at Clarabel's answer (≲1e-11) and far below any physically meaningful slack.
const BINDING_TOL: f64 = 1e-6;
/// Clarabel gap/feasibility tolerance (tol_gap_abs/rel, tol_feas). Measured on 62k binding
/// instances against `solve_exact`: 1e-8 (default) max error 3.6e-5; 1e-10 4.2e-6; 1e-11 6.7e-7
/// (median 1e-12). Each decade costs ~1 µs (~4 %) per solve: 1e-11 is ~+12 % over the default.
const SOLVER_TOL: f64 = 1e-11;
/// Relative feasibility tolerance of the exact enumeration.
const EXACT_TOL: f64 = 1e-12;

/// One constraint `aᵀu ≥ b` with ‖a‖ = 1.
#[derive(Clone, Copy, Debug)]
struct Row {
    a: Vec2,
    b: f64,
}

impl Row {
    #[inline]
    fn residual(&self, u: &Vec2) -> f64 {
        self.a.dot(u) - self.b
    }
}

/// The barrier rows for the given neighbours, normalised; `None` if a neighbour coincides with
/// p_i (the row 0ᵀu ≥ γD² is then unsatisfiable, since D > 0).
fn barrier_rows(p_i: Vec2, neighbours: &[Vec2], params: &CbfParams) -> Option<Vec<Row>> {
    let d2 = params.collision_distance_m * params.collision_distance_m;
    let mut rows = Vec::with_capacity(neighbours.len());
    for p_j in neighbours {
        let diff = p_i - p_j;
        let a = 2.0 * diff;
        let b = -params.barrier_gain * (diff.norm_squared() - d2);
        let n = a.norm();
        if n > 0.0 && n.is_finite() {
            rows.push(Row { a: a / n, b: b / n });
        } else if b > 0.0 {
            // Zero row (p_i == p_j, or a difference so small its norm underflows): 0 ≥ b fails.
            return None;
        }
        // A zero row with b ≤ 0 is always satisfied: drop it.
    }
    Some(rows)
}

/// The four box rows ±u_x ≥ −u_max, ±u_y ≥ −u_max.
fn box_rows(u_max: f64) -> [Row; 4] {
    [
        Row { a: Vec2::new(1.0, 0.0), b: -u_max },
        Row { a: Vec2::new(-1.0, 0.0), b: -u_max },
        Row { a: Vec2::new(0.0, 1.0), b: -u_max },
        Row { a: Vec2::new(0.0, -1.0), b: -u_max },
    ]
}

#[inline]
fn clamp_box(u: Vec2, u_max: f64) -> Vec2 {
    Vec2::new(u.x.clamp(-u_max, u_max), u.y.clamp(-u_max, u_max))
}

fn all_finite(p_i: Vec2, u_nom: Vec2, neighbours: &[Vec2]) -> bool {
    p_i.iter().chain(u_nom.iter()).chain(neighbours.iter().flat_map(|p| p.iter())).all(|v| v.is_finite())
}

fn count_binding(rows: &[Row], u: &Vec2) -> usize {
    rows.iter().filter(|r| r.residual(u).abs() <= BINDING_TOL).count()
}

/// The safe command: zero velocity (hover). It is inside the box, and while every
/// h_ij = ‖p_i − p_j‖² − D² ≥ 0 it satisfies every barrier row (0 ≥ −γh_ij), so a robot that
/// cannot solve stops rather than moving unsafely.
fn fallback(status: &'static str, rows: &[Row], iterations: u32) -> CbfOutput {
    log::warn!("CBF-QP fallback to zero velocity (hover): {status}");
    let u = Vec2::zeros();
    CbfOutput { u, kind: SolveKind::Fallback, binding: count_binding(rows, &u), iterations, status }
}

fn status_name(s: SolverStatus) -> &'static str {
    match s {
        SolverStatus::Unsolved => "Unsolved",
        SolverStatus::Solved => "Solved",
        SolverStatus::PrimalInfeasible => "PrimalInfeasible",
        SolverStatus::DualInfeasible => "DualInfeasible",
        SolverStatus::AlmostSolved => "AlmostSolved",
        SolverStatus::AlmostPrimalInfeasible => "AlmostPrimalInfeasible",
        SolverStatus::AlmostDualInfeasible => "AlmostDualInfeasible",
        SolverStatus::MaxIterations => "MaxIterations",
        SolverStatus::MaxTime => "MaxTime",
        SolverStatus::NumericalError => "NumericalError",
        SolverStatus::InsufficientProgress => "InsufficientProgress",
        SolverStatus::CallbackTerminated => "CallbackTerminated",
    }
}

fn verification_failed(s: SolverStatus) -> &'static str {
    match s {
        SolverStatus::Solved => "VerificationFailed(Solved)",
        _ => "VerificationFailed(AlmostSolved)",
    }
}

/// Quiet, single-threaded, tolerances `tol`, equilibration OFF: the rows are already unit-norm
/// and P = I, so scaling buys nothing, and with it on one of 20k seeded instances (feasible,
/// two neighbours closer than D) cycled to MaxIterations; off, it solved in 9 iterations.
fn solver_settings(tol: f64) -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        tol_gap_abs: tol,
        tol_gap_rel: tol,
        tol_feas: tol,
        equilibrate_enable: false,
        max_threads: 1,
        ..DefaultSettings::default()
    }
}

/// Solves `min ½‖u‖² − u_nomᵀu` (same minimiser as ‖u − u_nom‖²) over `rows` with a fresh
/// Clarabel solver (reusing one with equilibration gave wrong answers). Each row `aᵀu ≥ b` is
/// written as `−aᵀu + s = −b, s ≥ 0`. Returns (status, x if finite, iterations).
fn clarabel_solve(u_nom: Vec2, rows: &[Row], tol: f64) -> Result<(SolverStatus, Option<Vec2>, u32), ()> {
    let p = CscMatrix::new(2, 2, vec![0, 1, 2], vec![0, 1], vec![1.0, 1.0]);
    let q = [-u_nom.x, -u_nom.y];
    // Column-major A without explicit zeros (box rows have one zero entry each).
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
    for col in 0..2 {
        for (i, r) in rows.iter().enumerate() {
            if r.a[col] != 0.0 {
                rowval.push(i);
                nzval.push(-r.a[col]);
            }
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows.len(), 2, colptr, rowval, nzval);
    let b: Vec<f64> = rows.iter().map(|r| -r.b).collect();
    let cones: [SupportedConeT<f64>; 1] = [NonnegativeConeT(rows.len())];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, solver_settings(tol)).map_err(|_| ())?;
    solver.solve();
    let sol = &solver.solution;
    let x = (sol.x.len() == 2 && sol.x.iter().all(|v| v.is_finite())).then(|| Vec2::new(sol.x[0], sol.x[1]));
    Ok((sol.status, x, sol.iterations))
}

/// min ‖u − u_nom‖² s.t. 2(p_i − p_j)ᵀu ≥ −γ(‖p_i − p_j‖² − D²) for each neighbour p_j, |u_x|,|u_y| ≤ u_max.
///
/// Never panics and never returns NaN: non-finite inputs, invalid params, an infeasible
/// problem or any solver failure give [`SolveKind::Fallback`] with u = 0 (logged with `warn!`).
pub fn filter(p_i: Vec2, u_nom: Vec2, neighbours: &[Vec2], params: &CbfParams) -> CbfOutput {
    if !all_finite(p_i, u_nom, neighbours) {
        return fallback("NonFiniteInput", &[], 0);
    }
    if !params.is_valid() {
        return fallback("InvalidParams", &[], 0);
    }
    let u_max = params.max_speed_mps;
    let Some(barriers) = barrier_rows(p_i, neighbours, params) else {
        return fallback("CoincidentNeighbour", &[], 0);
    };

    // Fast path. The objective is separable, (u_x − n_x)² + (u_y − n_y)², and the box is a product
    // of intervals, so the clamp is the minimiser over the box alone. The QP's feasible set is a
    // subset of the box; if the clamp lies in it, it is the QP's exact optimum.
    let u_clamped = clamp_box(u_nom, u_max);
    if barriers.iter().all(|r| r.residual(&u_clamped) >= FAST_PATH_MARGIN) {
        return CbfOutput { u: u_clamped, kind: SolveKind::Clamped, binding: 0, iterations: 0, status: "Clamped" };
    }

    let mut rows = barriers.clone();
    rows.extend_from_slice(&box_rows(u_max));
    let Ok((status, x, iterations)) = clarabel_solve(u_nom, &rows, SOLVER_TOL) else {
        return fallback("SetupError", &barriers, 0);
    };
    match accept(status, x, &barriers, u_max) {
        Ok(u) => CbfOutput {
            u,
            kind: SolveKind::Solved,
            binding: count_binding(&barriers, &u),
            iterations,
            status: status_name(status),
        },
        Err(reason) => fallback(reason, &barriers, iterations),
    }
}

/// The status policy: `Solved` and `AlmostSolved` are accepted only if x is finite and, after
/// clamping to the box (removing interior-point overshoot), violates no barrier row by more
/// than `VERIFY_TOL`; every other status is rejected. `Err` carries the fallback reason.
fn accept(status: SolverStatus, x: Option<Vec2>, barriers: &[Row], u_max: f64) -> Result<Vec2, &'static str> {
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let u = clamp_box(x.ok_or("NonFiniteSolution")?, u_max);
            if barriers.iter().all(|r| r.residual(&u) >= -VERIFY_TOL) {
                Ok(u)
            } else {
                Err(verification_failed(status))
            }
        }
        other => Err(status_name(other)),
    }
}

/// Exact solution of the same QP by enumerating active sets in 2-D (tests, cross-checks).
///
/// The feasible set is a convex polygon, so the optimum is u_nom itself, the projection of u_nom
/// onto one constraint line, or the intersection of two lines; the nearest feasible candidate
/// (relative tolerance 1e-12) is returned. `None` if the problem is infeasible, an input is
/// non-finite or the params are invalid.
pub fn solve_exact(p_i: Vec2, u_nom: Vec2, neighbours: &[Vec2], params: &CbfParams) -> Option<Vec2> {
    if !all_finite(p_i, u_nom, neighbours) || !params.is_valid() {
        return None;
    }
    let mut rows = barrier_rows(p_i, neighbours, params)?;
    rows.extend_from_slice(&box_rows(params.max_speed_mps));
    let feasible = |u: &Vec2| rows.iter().all(|r| r.residual(u) >= -EXACT_TOL * (1.0 + r.b.abs() + u.norm()));

    let mut best: Option<(f64, Vec2)> = None;
    let mut consider = |u: Vec2| {
        if u.iter().all(|v| v.is_finite()) && feasible(&u) {
            let d = (u - u_nom).norm_squared();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, u));
            }
        }
    };
    consider(u_nom);
    for r in &rows {
        // Projection onto the line aᵀu = b (‖a‖ = 1).
        consider(u_nom - r.residual(&u_nom) * r.a);
    }
    for (k, r1) in rows.iter().enumerate() {
        for r2 in &rows[k + 1..] {
            let det = r1.a.x * r2.a.y - r1.a.y * r2.a.x;
            if det.abs() > 1e-14 {
                consider(Vec2::new((r1.b * r2.a.y - r1.a.y * r2.b) / det, (r1.a.x * r2.b - r1.b * r2.a.x) / det));
            }
        }
    }
    best.map(|(_, u)| u)
}

/// Running counts over many [`filter`] calls, for logs and experiment summaries.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CbfStats {
    pub solves: u64,
    pub clamped: u64,
    /// Accepted Clarabel solutions (including `AlmostSolved`).
    pub solved: u64,
    /// Of `solved`, how many had status `AlmostSolved`.
    pub almost_solved: u64,
    pub fallbacks: u64,
    pub binding_rows_total: u64,
    pub max_iterations: u32,
}

impl CbfStats {
    /// Adds one filter result.
    pub fn record(&mut self, out: &CbfOutput) {
        self.solves += 1;
        match out.kind {
            SolveKind::Clamped => self.clamped += 1,
            SolveKind::Solved => {
                self.solved += 1;
                if out.status == "AlmostSolved" {
                    self.almost_solved += 1;
                }
            }
            SolveKind::Fallback => self.fallbacks += 1,
        }
        self.binding_rows_total += out.binding as u64;
        self.max_iterations = self.max_iterations.max(out.iterations);
    }

    /// Combines counts from another accumulator (e.g. another robot or thread).
    pub fn merge(&mut self, other: &CbfStats) {
        self.solves += other.solves;
        self.clamped += other.clamped;
        self.solved += other.solved;
        self.almost_solved += other.almost_solved;
        self.fallbacks += other.fallbacks;
        self.binding_rows_total += other.binding_rows_total;
        self.max_iterations = self.max_iterations.max(other.max_iterations);
    }
}
