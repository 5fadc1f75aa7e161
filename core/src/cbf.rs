//! Control-barrier-function QP per robot (Section V-B), solved with Clarabel.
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
    /// D: the least distance between two robots, m.
    pub collision_distance_m: f64,
    /// γ of the barrier rows.
    pub barrier_gain: f64,
    /// The actuator box, per axis (the paper's −u_lb = u_ub): |u_x|, |u_y| ≤ this, m/s, so a
    /// robot's speed reaches √2 × this.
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

    /// Same test as [`Self::validate`] without building error strings (hot path).
    fn is_valid(&self) -> bool {
        [self.collision_distance_m, self.barrier_gain, self.max_speed_mps].iter().all(|v| v.is_finite() && *v > 0.0)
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
    /// How the command was decided (the solver's status, or why it fell back).
    pub status: CbfStatus,
}

/// How one command was decided: [`CbfStatus::Clamped`] (fast path), Clarabel's status for a
/// solver run, or the reason for a fallback decided before or after the solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum CbfStatus {
    /// The clamped nominal satisfied every barrier; no solver ran.
    Clamped,
    // Clarabel's statuses.
    Solved,
    AlmostSolved,
    Unsolved,
    PrimalInfeasible,
    DualInfeasible,
    AlmostPrimalInfeasible,
    AlmostDualInfeasible,
    MaxIterations,
    MaxTime,
    NumericalError,
    InsufficientProgress,
    CallbackTerminated,
    // Fallbacks decided outside the solver.
    NonFiniteInput,
    InvalidParams,
    CoincidentNeighbour,
    SetupError,
    NonFiniteSolution,
    /// `Solved` with a solution that violates a barrier row beyond tolerance.
    VerificationFailedSolved,
    /// `AlmostSolved` with a solution that violates a barrier row beyond tolerance.
    VerificationFailedAlmostSolved,
}

impl CbfStatus {
    /// The name in logs (Clarabel's spelling for its statuses).
    pub fn as_str(self) -> &'static str {
        use CbfStatus::*;
        match self {
            Clamped => "Clamped",
            Solved => "Solved",
            AlmostSolved => "AlmostSolved",
            Unsolved => "Unsolved",
            PrimalInfeasible => "PrimalInfeasible",
            DualInfeasible => "DualInfeasible",
            AlmostPrimalInfeasible => "AlmostPrimalInfeasible",
            AlmostDualInfeasible => "AlmostDualInfeasible",
            MaxIterations => "MaxIterations",
            MaxTime => "MaxTime",
            NumericalError => "NumericalError",
            InsufficientProgress => "InsufficientProgress",
            CallbackTerminated => "CallbackTerminated",
            NonFiniteInput => "NonFiniteInput",
            InvalidParams => "InvalidParams",
            CoincidentNeighbour => "CoincidentNeighbour",
            SetupError => "SetupError",
            NonFiniteSolution => "NonFiniteSolution",
            VerificationFailedSolved => "VerificationFailed(Solved)",
            VerificationFailedAlmostSolved => "VerificationFailed(AlmostSolved)",
        }
    }
}

impl std::fmt::Display for CbfStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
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
fn fallback(status: CbfStatus, rows: &[Row], iterations: u32) -> CbfOutput {
    fallback_with(status, rows, iterations, Vec2::zeros())
}

fn fallback_with(status: CbfStatus, rows: &[Row], iterations: u32, u: Vec2) -> CbfOutput {
    log::warn!("CBF-QP fallback to ({:.3}, {:.3}) m/s: {status}", u.x, u.y);
    CbfOutput { u, kind: SolveKind::Fallback, binding: count_binding(rows, &u), iterations, status }
}

/// The fallback when the QP cannot be solved. If some neighbours are already closer than D
/// (h_ij < 0: robots that start overlapping, or were pushed together), hovering would keep them
/// there for ever, and the barrier rows are then often infeasible within the box (they ask for
/// separation faster than u_max). The robot instead moves straight away from them, directions
/// weighted by the violation D² − d², at the largest speed the box allows. If nobody is inside
/// D, or the directions cancel, the command is zero (hover), which then satisfies every row.
pub fn separation_command(p_i: Vec2, neighbours: &[Vec2], params: &CbfParams) -> Vec2 {
    let d2 = params.collision_distance_m * params.collision_distance_m;
    let mut dir = Vec2::zeros();
    for q in neighbours {
        let v = p_i - q;
        let n2 = v.norm_squared();
        if n2 < d2 && n2 > 0.0 {
            dir += v / n2.sqrt() * (d2 - n2);
        }
    }
    let m = dir.x.abs().max(dir.y.abs());
    if !m.is_finite() || m <= 1e-12 * d2 {
        return Vec2::zeros();
    }
    dir / m * params.max_speed_mps
}

fn status_name(s: SolverStatus) -> CbfStatus {
    match s {
        SolverStatus::Unsolved => CbfStatus::Unsolved,
        SolverStatus::Solved => CbfStatus::Solved,
        SolverStatus::PrimalInfeasible => CbfStatus::PrimalInfeasible,
        SolverStatus::DualInfeasible => CbfStatus::DualInfeasible,
        SolverStatus::AlmostSolved => CbfStatus::AlmostSolved,
        SolverStatus::AlmostPrimalInfeasible => CbfStatus::AlmostPrimalInfeasible,
        SolverStatus::AlmostDualInfeasible => CbfStatus::AlmostDualInfeasible,
        SolverStatus::MaxIterations => CbfStatus::MaxIterations,
        SolverStatus::MaxTime => CbfStatus::MaxTime,
        SolverStatus::NumericalError => CbfStatus::NumericalError,
        SolverStatus::InsufficientProgress => CbfStatus::InsufficientProgress,
        SolverStatus::CallbackTerminated => CbfStatus::CallbackTerminated,
    }
}

fn verification_failed(s: SolverStatus) -> CbfStatus {
    match s {
        SolverStatus::Solved => CbfStatus::VerificationFailedSolved,
        _ => CbfStatus::VerificationFailedAlmostSolved,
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
/// problem or any solver failure give [`SolveKind::Fallback`] (logged with `warn!`) with
/// u = [`separation_command`]: zero (hover) unless some neighbour is already inside D.
pub fn filter(p_i: Vec2, u_nom: Vec2, neighbours: &[Vec2], params: &CbfParams) -> CbfOutput {
    if !all_finite(p_i, u_nom, neighbours) {
        return fallback(CbfStatus::NonFiniteInput, &[], 0);
    }
    if !params.is_valid() {
        return fallback(CbfStatus::InvalidParams, &[], 0);
    }
    let u_max = params.max_speed_mps;
    let Some(barriers) = barrier_rows(p_i, neighbours, params) else {
        return fallback(CbfStatus::CoincidentNeighbour, &[], 0);
    };

    // Fast path. The objective is separable, (u_x − n_x)² + (u_y − n_y)², and the box is a product
    // of intervals, so the clamp is the minimiser over the box alone. The QP's feasible set is a
    // subset of the box; if the clamp lies in it, it is the QP's exact optimum.
    let u_clamped = clamp_box(u_nom, u_max);
    if barriers.iter().all(|r| r.residual(&u_clamped) >= FAST_PATH_MARGIN) {
        return CbfOutput {
            u: u_clamped,
            kind: SolveKind::Clamped,
            binding: 0,
            iterations: 0,
            status: CbfStatus::Clamped,
        };
    }

    let mut rows = barriers.clone();
    rows.extend_from_slice(&box_rows(u_max));
    let Ok((status, x, iterations)) = clarabel_solve(u_nom, &rows, SOLVER_TOL) else {
        return fallback(CbfStatus::SetupError, &barriers, 0);
    };
    match accept(status, x, &barriers, u_max) {
        Ok(u) => CbfOutput {
            u,
            kind: SolveKind::Solved,
            binding: count_binding(&barriers, &u),
            iterations,
            status: status_name(status),
        },
        Err(reason) => fallback_with(reason, &barriers, iterations, separation_command(p_i, neighbours, params)),
    }
}

/// The status policy: `Solved` and `AlmostSolved` are accepted only if x is finite and, after
/// clamping to the box (removing interior-point overshoot), violates no barrier row by more
/// than `VERIFY_TOL`; every other status is rejected. `Err` carries the fallback reason.
fn accept(status: SolverStatus, x: Option<Vec2>, barriers: &[Row], u_max: f64) -> Result<Vec2, CbfStatus> {
    match status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let u = clamp_box(x.ok_or(CbfStatus::NonFiniteSolution)?, u_max);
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
                if out.status == CbfStatus::AlmostSolved {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::v2;
    use proptest::prelude::*;
    use rand::Rng as _;

    fn params() -> CbfParams {
        CbfParams::default()
    }

    /// Barrier residuals of `u` in the caller's (unnormalised) form: 2dᵀu + γ(‖d‖² − D²).
    fn raw_residuals(p_i: Vec2, u: Vec2, nbrs: &[Vec2], prm: &CbfParams) -> Vec<f64> {
        let d2 = prm.collision_distance_m.powi(2);
        nbrs.iter()
            .map(|p_j| {
                let d = p_i - p_j;
                2.0 * d.dot(&u) + prm.barrier_gain * (d.norm_squared() - d2)
            })
            .collect()
    }

    fn in_box(u: Vec2, u_max: f64) -> bool {
        u.x.abs() <= u_max && u.y.abs() <= u_max
    }

    #[test]
    fn validate_names_each_field() {
        assert!(params().validate("control.cbf").is_ok());
        let bad = [f64::NAN, f64::INFINITY, 0.0, -1.0];
        for v in bad {
            let mut p = params();
            p.collision_distance_m = v;
            assert_eq!(p.validate("c").unwrap_err().field, "c.collision_distance_m");
            let mut p = params();
            p.barrier_gain = v;
            assert_eq!(p.validate("c").unwrap_err().field, "c.barrier_gain");
            let mut p = params();
            p.max_speed_mps = v;
            assert_eq!(p.validate("c").unwrap_err().field, "c.max_speed_mps");
        }
    }

    #[test]
    fn no_neighbours_is_the_clamp() {
        let out = filter(v2(5.0, 5.0), v2(3.0, -0.5), &[], &params());
        assert_eq!(out.kind, SolveKind::Clamped);
        assert_eq!(out.u, v2(1.0, -0.5));
        assert_eq!((out.binding, out.iterations), (0, 0));
        assert_eq!(solve_exact(v2(5.0, 5.0), v2(3.0, -0.5), &[], &params()), Some(v2(1.0, -0.5)));
    }

    #[test]
    fn far_neighbour_leaves_nominal_unchanged() {
        // d = 2 m: the row allows approach speed γ(d² − D²)/(2d) ≈ 9.9 m/s, beyond the box.
        let out = filter(v2(0.0, 0.0), v2(0.7, 0.2), &[v2(2.0, 0.0)], &params());
        assert_eq!((out.kind, out.u), (SolveKind::Clamped, v2(0.7, 0.2)));
    }

    /// Head-on at distance d along x: the row is −2d·u_x ≥ −γ(d² − D²), i.e.
    /// u_x ≤ γ(d² − D²)/(2d); the constraints are then axis-aligned, so the optimum is the
    /// per-axis clamp of u_nom to [−u_max, min(u_max, that bound)] × [−u_max, u_max].
    #[test]
    fn head_on_matches_hand_solution() {
        let prm = params();
        let (dd, g, u_max) = (prm.collision_distance_m, prm.barrier_gain, prm.max_speed_mps);
        for (d, u_nom) in [(0.2, v2(0.8, 0.3)), (0.2, v2(0.8, 1.7)), (0.25, v2(2.5, -0.4)), (0.16, v2(1.0, 0.0))] {
            let bound = g * (d * d - dd * dd) / (2.0 * d);
            assert!(bound < u_nom.x.min(u_max), "case must bind");
            let expected = v2(u_nom.x.min(bound).clamp(-u_max, u_max), u_nom.y.clamp(-u_max, u_max));
            let nbrs = [v2(d, 0.0)];
            let exact = solve_exact(v2(0.0, 0.0), u_nom, &nbrs, &prm).unwrap();
            assert!((exact - expected).norm() < 1e-12, "{exact:?} vs {expected:?}");
            let out = filter(v2(0.0, 0.0), u_nom, &nbrs, &prm);
            assert_eq!(out.kind, SolveKind::Solved);
            assert!((out.u - expected).norm() < 1e-7, "{:?} vs {expected:?}", out.u);
            assert_eq!(out.binding, 1);
            assert!(out.iterations > 0);
        }
        // d = 0.2 gives the bound 10·(0.04 − 0.0225)/0.4 = 0.4375 exactly.
        let out = filter(v2(0.0, 0.0), v2(0.8, 0.3), &[v2(0.2, 0.0)], &prm);
        assert!((out.u - v2(0.4375, 0.3)).norm() < 1e-7);
    }

    /// A diagonal approach whose half-plane projection stays inside the box: the optimum is
    /// u_nom − min(0, aᵀu_nom − b)·a/‖a‖².
    #[test]
    fn diagonal_projection_matches_hand_solution() {
        let prm = params();
        let (p_i, p_j) = (v2(1.0, 1.0), v2(1.15, 1.12));
        let u_nom = v2(0.6, 0.1);
        let d = p_i - p_j;
        let (a, b) = (2.0 * d, -prm.barrier_gain * (d.norm_squared() - prm.collision_distance_m.powi(2)));
        let viol = a.dot(&u_nom) - b;
        assert!(viol < 0.0, "case must bind");
        let expected = u_nom - viol * a / a.norm_squared();
        assert!(in_box(expected, prm.max_speed_mps));
        let exact = solve_exact(p_i, u_nom, &[p_j], &prm).unwrap();
        assert!((exact - expected).norm() < 1e-12);
        let out = filter(p_i, u_nom, &[p_j], &prm);
        assert_eq!((out.kind, out.binding), (SolveKind::Solved, 1));
        assert!((out.u - expected).norm() < 1e-7);
    }

    /// Already closer than D on one side (h < 0): the row forces moving away at
    /// u_x ≤ −γ(D² − d²)/(2d) = −10·(0.0225 − 0.01)/0.2 = −0.625, so from u_nom = 0 the optimum is (−0.625, 0).
    #[test]
    fn too_close_on_one_side_moves_away() {
        let out = filter(v2(0.0, 0.0), v2(0.0, 0.0), &[v2(0.1, 0.0)], &params());
        assert_eq!(out.kind, SolveKind::Solved);
        assert!((out.u - v2(-0.625, 0.0)).norm() < 1e-7, "{:?}", out.u);
        assert_eq!(out.binding, 1);
    }

    #[test]
    fn infeasible_problems_fall_back_to_separation_or_hover() {
        let prm = params();
        let cases: [(&str, Vec<Vec2>); 3] = [
            // Closer than D on both sides: u_x ≤ −0.625 and u_x ≥ 0.625.
            ("both sides", vec![v2(0.1, 0.0), v2(-0.1, 0.0)]),
            // d = 0.01: must move away at ≥ 10·(0.0225 − 0.0001)/0.02 = 11.2 m/s, outside the box.
            ("too fast", vec![v2(0.01, 0.0)]),
            // Coincident: the row is 0ᵀu ≥ γD², unsatisfiable.
            ("coincident", vec![v2(0.0, 0.0), v2(1.0, 1.0)]),
        ];
        // Expected commands: sandwiched symmetrically → the directions cancel → hover; one
        // neighbour 1 cm to the right → straight left at u_max; coincident → hover.
        let expect = [Vec2::zeros(), v2(-1.0, 0.0), Vec2::zeros()];
        for ((name, nbrs), want) in cases.into_iter().zip(expect) {
            assert_eq!(solve_exact(v2(0.0, 0.0), v2(0.3, 0.2), &nbrs, &prm), None, "{name}");
            let out = filter(v2(0.0, 0.0), v2(0.3, 0.2), &nbrs, &prm);
            assert_eq!(out.kind, SolveKind::Fallback, "{name}");
            assert!((out.u - want).norm() < 1e-12, "{name}: {:?}", out.u);
            assert_ne!(out.status, CbfStatus::Solved, "{name}");
        }
        let out = filter(v2(0.0, 0.0), v2(0.3, 0.2), &[v2(0.0, 0.0)], &prm);
        assert_eq!(out.status, CbfStatus::CoincidentNeighbour);
    }

    #[test]
    fn non_finite_inputs_fall_back_without_panicking() {
        let prm = params();
        let good = (v2(0.0, 0.0), v2(0.5, 0.5), vec![v2(0.2, 0.0)]);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let cases = [
                (v2(bad, 0.0), good.1, good.2.clone()),
                (good.0, v2(0.0, bad), good.2.clone()),
                (good.0, good.1, vec![v2(0.2, 0.0), v2(bad, 1.0)]),
            ];
            for (p, u, n) in cases {
                let out = filter(p, u, &n, &prm);
                assert_eq!(
                    (out.kind, out.u, out.status),
                    (SolveKind::Fallback, Vec2::zeros(), CbfStatus::NonFiniteInput)
                );
                assert_eq!(solve_exact(p, u, &n, &prm), None);
            }
            let mut p = prm.clone();
            p.barrier_gain = bad;
            let out = filter(good.0, good.1, &good.2, &p);
            assert_eq!((out.kind, out.status), (SolveKind::Fallback, CbfStatus::InvalidParams));
        }
    }

    #[test]
    fn status_policy() {
        let rows = barrier_rows(v2(0.0, 0.0), &[v2(0.2, 0.0)], &params()).unwrap(); // u_x ≤ 0.4375
        let ok = Some(v2(0.4375, 0.3));
        assert_eq!(accept(SolverStatus::Solved, ok, &rows, 1.0), Ok(v2(0.4375, 0.3)));
        assert_eq!(accept(SolverStatus::AlmostSolved, ok, &rows, 1.0), Ok(v2(0.4375, 0.3)));
        // Interior-point overshoot of the box is clamped away.
        assert_eq!(accept(SolverStatus::Solved, Some(v2(0.1, 1.0 + 1e-9)), &rows, 1.0), Ok(v2(0.1, 1.0)));
        let bad = Some(v2(0.4376, 0.3));
        assert_eq!(accept(SolverStatus::Solved, bad, &rows, 1.0), Err(CbfStatus::VerificationFailedSolved));
        assert_eq!(accept(SolverStatus::AlmostSolved, bad, &rows, 1.0), Err(CbfStatus::VerificationFailedAlmostSolved));
        assert_eq!(accept(SolverStatus::Solved, None, &rows, 1.0), Err(CbfStatus::NonFiniteSolution));
        for s in [
            SolverStatus::PrimalInfeasible,
            SolverStatus::DualInfeasible,
            SolverStatus::AlmostPrimalInfeasible,
            SolverStatus::MaxIterations,
            SolverStatus::NumericalError,
            SolverStatus::InsufficientProgress,
            SolverStatus::Unsolved,
        ] {
            // Rejected even when x happens to be feasible.
            assert_eq!(accept(s, ok, &rows, 1.0), Err(status_name(s)));
        }
    }

    /// Random instance: p_i in the field, 0–6 neighbours within 2R = 4.22 m (40 % of them at
    /// 0.08–0.4 m, where barriers can bind inside the box and some are closer than D), u_nom per
    /// axis in ±3 m/s, half the time aimed at the first neighbour.
    fn instance(rng: &mut crate::rng::Rng) -> (Vec2, Vec2, Vec<Vec2>) {
        let p_i = v2(rng.random_range(0.0..20.0), rng.random_range(0.0..20.0));
        let k = rng.random_range(0..=6usize);
        let nbrs: Vec<Vec2> = (0..k)
            .map(|_| {
                let r = if rng.random_bool(0.4) { rng.random_range(0.08..0.4) } else { rng.random_range(0.4..4.22) };
                let th: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                p_i + r * v2(th.cos(), th.sin())
            })
            .collect();
        let mut u_nom = v2(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
        if k > 0 && rng.random_bool(0.5) {
            let dir = (nbrs[0] - p_i).normalize();
            u_nom = rng.random_range(0.2..3.0) * dir + 0.3 * u_nom;
        }
        (p_i, u_nom, nbrs)
    }

    /// Filter vs exact on 5000 seeded instances. Tolerance 1e-5: over 200k instances (62k
    /// binding) at SOLVER_TOL = 1e-11 the worst error measured was 6.7e-7, median 1e-12; the
    /// largest errors sit along a binding line next to a nearly-active box edge.
    #[test]
    fn filter_agrees_with_exact_on_random_instances() {
        let prm = params();
        let mut rng = crate::rng::rng(2024, 0);
        let mut errs = Vec::new();
        let mut stats = CbfStats::default();
        for _ in 0..5000 {
            let (p, u_nom, nbrs) = instance(&mut rng);
            let exact = solve_exact(p, u_nom, &nbrs, &prm);
            let out = filter(p, u_nom, &nbrs, &prm);
            stats.record(&out);
            assert!(in_box(out.u, prm.max_speed_mps) && out.u.iter().all(|v| v.is_finite()));
            let all_safe = raw_residuals(p, Vec2::zeros(), &nbrs, &prm).iter().all(|&r| r >= 0.0);
            match exact {
                Some(e) => {
                    assert_ne!(out.kind, SolveKind::Fallback, "feasible instance fell back: {out:?}");
                    let err = (out.u - e).norm();
                    assert!(err <= 1e-5, "error {err:e}: {out:?} vs {e:?}");
                    if out.kind == SolveKind::Clamped {
                        assert!(err <= 1e-12);
                    } else {
                        // The clamp violated a row, so some row must be active at the optimum.
                        assert!(out.binding >= 1);
                        errs.push(err);
                    }
                    let rows = barrier_rows(p, &nbrs, &prm).unwrap();
                    assert!(rows.iter().all(|r| r.residual(&out.u) >= -VERIFY_TOL));
                }
                None => {
                    assert!(!all_safe, "u = 0 is feasible whenever every h ≥ 0");
                    assert_eq!(out.kind, SolveKind::Fallback);
                    assert_eq!(out.u, separation_command(p, &nbrs, &prm));
                }
            }
        }
        errs.sort_by(f64::total_cmp);
        eprintln!(
            "filter vs exact over {} solved: max {:e}, median {:e}; {stats:?}",
            errs.len(),
            errs[errs.len() - 1],
            errs[errs.len() / 2]
        );
        // The set must exercise every path.
        assert!(stats.solved > 1000 && stats.clamped > 1000 && stats.fallbacks > 50, "{stats:?}");
        assert_eq!(stats.solves, 5000);
        assert_eq!(stats.almost_solved, 0);
    }

    #[test]
    fn stats_record_merge_and_round_trip() {
        let prm = params();
        let mut a = CbfStats::default();
        a.record(&filter(v2(0.0, 0.0), v2(3.0, 0.0), &[], &prm));
        a.record(&filter(v2(0.0, 0.0), v2(0.8, 0.3), &[v2(0.2, 0.0)], &prm));
        let mut b = CbfStats::default();
        b.record(&filter(v2(0.0, 0.0), v2(0.3, 0.2), &[v2(0.1, 0.0), v2(-0.1, 0.0)], &prm));
        assert_eq!((a.solves, a.clamped, a.solved, a.fallbacks, a.binding_rows_total), (2, 1, 1, 0, 1));
        assert!(a.max_iterations > 0);
        let mut m = a.clone();
        m.merge(&b);
        assert_eq!((m.solves, m.clamped, m.solved, m.fallbacks), (3, 1, 1, 1));
        assert_eq!(m.max_iterations, a.max_iterations.max(b.max_iterations));
        let back: CbfStats = serde_norway::from_str(&serde_norway::to_string(&m).unwrap()).unwrap();
        assert_eq!(back, m);
    }

    proptest! {
        /// Whatever the (finite, possibly extreme) input: u in the box, finite; the separation command on fallback;
        /// accepted solutions satisfy every row.
        #[test]
        fn output_always_in_box_and_finite(
            px in -50.0..50.0f64, py in -50.0..50.0f64,
            ux in -1e3..1e3f64, uy in -1e3..1e3f64,
            offs in proptest::collection::vec((-1.0..1.0f64, -1.0..1.0f64, 0.0..4.22f64), 0..8),
            u_max in 0.05..5.0f64, gamma in 0.1..100.0f64, dd in 0.01..1.0f64,
        ) {
            let prm = CbfParams { collision_distance_m: dd, barrier_gain: gamma, max_speed_mps: u_max };
            let p = v2(px, py);
            let nbrs: Vec<Vec2> = offs.iter().map(|&(x, y, r)| p + r * v2(x, y)).collect();
            let out = filter(p, v2(ux, uy), &nbrs, &prm);
            prop_assert!(out.u.iter().all(|v| v.is_finite()));
            prop_assert!(in_box(out.u, u_max));
            match out.kind {
                SolveKind::Fallback => prop_assert_eq!(out.u, separation_command(p, &nbrs, &prm)),
                _ => {
                    let rows = barrier_rows(p, &nbrs, &prm).unwrap();
                    prop_assert!(rows.iter().all(|r| r.residual(&out.u) >= -VERIFY_TOL));
                    prop_assert!(out.binding <= nbrs.len());
                }
            }
            if let Some(e) = solve_exact(p, v2(ux, uy), &nbrs, &prm) {
                prop_assert!(in_box(e, u_max * (1.0 + 1e-12)) && e.iter().all(|v| v.is_finite()));
            }
        }
    }
}
