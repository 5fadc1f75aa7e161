//! Area-of-importance model (eq 5) and its time-varying density (eq 6) on a raster per region.
//!
//! The raster is aligned to the field's lattice (cell edges at `field.min + k·res`), so the
//! targeted squares are covered exactly by whole cells. A cell belongs to region Q^j when its
//! centre does. eq (6) is integrated exactly over each step: cells in ∪S_i decay by
//! `e^{−δ·dt}`; every other cell recovers toward φ̂ in closed form. Recovery is applied
//! lazily (a cell stores its value and the step it was last written), so a step costs only
//! the cells inside the robots' sensing sets, whatever the region's size.

use crate::error::{check, non_negative, positive};
use crate::geom::{v2, ConvexPolygon, Vec2};
pub use crate::raster::{RasterGeom, RegionRaster};
use crate::sensing::{disc_region_row, for_each_sensing_row, Sensor};
use crate::ConfigError;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Parameters of eqs (5) and (6) and of the raster (Table 2: c_f 0.3, k 0.433, σ 0.5 m,
/// sensing rate δ 2.5 /s, recovery rate δ̄ 0.06 /s).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DensityParams {
    /// c_f, the model's floor.
    pub floor: f64,
    /// k, the Gaussian gain.
    pub gain: f64,
    /// σ of Σ = σ² I.
    pub sigma_m: f64,
    /// δ (under-bar): decay rate of φ inside the sensing sets.
    pub sensing_rate_per_s: f64,
    /// δ̄: recovery rate of φ toward φ̂ elsewhere.
    pub recovery_rate_per_s: f64,
    /// Raster cell width; must divide the grid size.
    pub resolution_m: f64,
}

impl DensityParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        non_negative(self.floor, &format!("{prefix}.floor"))?;
        check(self.floor <= 1.0, format!("{prefix}.floor"), format!("must be ≤ 1, got {}", self.floor))?;
        non_negative(self.gain, &format!("{prefix}.gain"))?;
        check(self.gain <= 1.0, format!("{prefix}.gain"), format!("k must lie in [0, 1], got {}", self.gain))?;
        positive(self.sigma_m, &format!("{prefix}.sigma_m"))?;
        positive(self.sensing_rate_per_s, &format!("{prefix}.sensing_rate_per_s"))?;
        positive(self.recovery_rate_per_s, &format!("{prefix}.recovery_rate_per_s"))?;
        positive(self.resolution_m, &format!("{prefix}.resolution_m"))?;
        Ok(())
    }

    /// φ_i(q) of eq (5) for a squared distance `d2` to h_i.
    #[inline]
    pub fn gaussian(&self, d2: f64) -> f64 {
        (-d2 / (2.0 * self.sigma_m * self.sigma_m)).exp()
    }

    /// Distance beyond which a Gaussian term is below 1e-16 and is left out.
    pub fn cutoff_m(&self) -> f64 {
        9.0 * self.sigma_m
    }
}

/// The paper's guideline for k (Section V-A): the largest k with
/// c_f + k(1 + 4e^{−D_s²/2σ²} + 4e^{−2D_s²/2σ²}) < 1, i.e. a grid and its 8 neighbours.
pub fn gain_bound(floor: f64, sigma_m: f64, grid_size_m: f64) -> f64 {
    let a = (-(grid_size_m * grid_size_m) / (2.0 * sigma_m * sigma_m)).exp();
    let b = (-2.0 * grid_size_m * grid_size_m / (2.0 * sigma_m * sigma_m)).exp();
    (1.0 - floor) / (1.0 + 4.0 * a + 4.0 * b)
}

/// φ̂(q) = c_f + k Σ_i φ_i(q) over the given grid centres (eq 5).
pub fn model_value(p: &DensityParams, centres: &[Vec2], q: Vec2) -> f64 {
    let c2 = p.cutoff_m() * p.cutoff_m();
    p.floor
        + p.gain
            * centres
                .iter()
                .map(|h| (q - h).norm_squared())
                .filter(|d2| *d2 <= c2)
                .map(|d2| p.gaussian(d2))
                .sum::<f64>()
}

/// The maximum of φ̂ over the targeted squares (sampled on a lattice of spacing D_s/8 and at
/// every centre), using every grid of the set: a region holds a subset, so this bounds every
/// region's model. Used by config validation to reject a model above 1.
pub fn model_maximum(p: &DensityParams, centres: &[Vec2], grid_size_m: f64) -> f64 {
    if centres.is_empty() {
        return p.floor;
    }
    // Bucket centres by grid so each sample only visits nearby centres.
    let (mut lo, mut hi) = (centres[0], centres[0]);
    for c in centres {
        lo = v2(lo.x.min(c.x), lo.y.min(c.y));
        hi = v2(hi.x.max(c.x), hi.y.max(c.y));
    }
    let nx = ((hi.x - lo.x) / grid_size_m).round() as i64 + 1;
    let ny = ((hi.y - lo.y) / grid_size_m).round() as i64 + 1;
    let mut buckets: Vec<Vec<Vec2>> = vec![Vec::new(); (nx * ny) as usize];
    for c in centres {
        let ix = ((c.x - lo.x) / grid_size_m).round() as i64;
        let iy = ((c.y - lo.y) / grid_size_m).round() as i64;
        buckets[(iy * nx + ix) as usize].push(*c);
    }
    let reach = (p.cutoff_m() / grid_size_m).ceil() as i64 + 1;
    let c2 = p.cutoff_m() * p.cutoff_m();
    let steps = 8;
    let mut best = p.floor;
    for c in centres {
        let cx = ((c.x - lo.x) / grid_size_m).round() as i64;
        let cy = ((c.y - lo.y) / grid_size_m).round() as i64;
        for sy in 0..=steps {
            for sx in 0..=steps {
                let q = *c + v2(sx as f64 / steps as f64 - 0.5, sy as f64 / steps as f64 - 0.5) * grid_size_m;
                let mut sum = 0.0;
                for by in (cy - reach).max(0)..=(cy + reach).min(ny - 1) {
                    for bx in (cx - reach).max(0)..=(cx + reach).min(nx - 1) {
                        for h in &buckets[(by * nx + bx) as usize] {
                            let d2 = (q - h).norm_squared();
                            if d2 <= c2 {
                                sum += p.gaussian(d2);
                            }
                        }
                    }
                }
                best = best.max(p.floor + p.gain * sum);
            }
        }
    }
    best
}

/// A window of φ values around one robot: what a density server sends a controller.
/// Cells of the window outside the disc ∩ region are 0 and never read.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Patch {
    /// Raster index of the window's first cell.
    pub ix0: i32,
    pub iy0: i32,
    pub width: u32,
    pub height: u32,
    /// Row-major, `height` rows of `width`.
    pub values: Vec<f64>,
}

impl Patch {
    /// φ at raster cell (ix, iy), if the window holds it.
    #[inline]
    pub fn get(&self, ix: i32, iy: i32) -> Option<f64> {
        let (x, y) = (ix - self.ix0, iy - self.iy0);
        if x < 0 || y < 0 || x >= self.width as i32 || y >= self.height as i32 {
            return None;
        }
        Some(self.values[y as usize * self.width as usize + x as usize])
    }

    /// The contiguous slice of row `iy`, columns `lo..=hi` (which must lie in the window).
    #[inline]
    pub fn row(&self, iy: i32, lo: i32, hi: i32) -> Option<&[f64]> {
        let y = iy - self.iy0;
        let (a, b) = (lo - self.ix0, hi - self.ix0);
        if y < 0 || y >= self.height as i32 || a < 0 || b >= self.width as i32 || a > b {
            return None;
        }
        let base = y as usize * self.width as usize;
        Some(&self.values[base + a as usize..=base + b as usize])
    }
}

/// The immutable part of a region's density: raster, φ̂ (eq 5), masks. Shared (Arc) by every
/// run of the same (targets, ℓ, dt).
#[derive(Debug)]
pub struct DensityModel {
    pub geom: RasterGeom,
    pub hull: ConvexPolygon,
    /// geom + hull + per-row spans, for the row walks.
    pub raster: RegionRaster,
    /// φ̂ per cell (0 outside the region).
    pub phi_hat: Vec<f64>,
    /// Cells inside this region's targeted squares H^j (for ζ).
    pub target_cells: Vec<u32>,
    /// ∫_{H^j} φ̂ dq.
    pub model_integral: f64,
    /// e^{−δ·dt}.
    pub sense_factor: f64,
    /// recovery[n] = e^{−δ̄·n·dt}, for lazy recovery over n steps.
    recovery: Vec<f64>,
    recovery_rate_dt: f64,
    params: DensityParams,
}

const RECOVERY_TABLE: usize = 1 << 15;

impl DensityModel {
    /// φ̂ of one region (eq 5) on a raster aligned to the field's lattice, from the centres of
    /// its grids: the one construction every engine (headless, DDS nodes) uses.
    pub fn for_region(
        params: &DensityParams,
        region: &crate::region::Region,
        grid_centres: &[Vec2],
        field: &crate::geom::Field,
        dt_s: f64,
    ) -> DensityModel {
        DensityModel::new(params, &region.hull, grid_centres, field.grid_size, field.min, dt_s)
    }

    /// Builds the model of one region from its hull and its grids' centres.
    pub fn new(
        params: &DensityParams,
        hull: &ConvexPolygon,
        grid_centres: &[Vec2],
        grid_size_m: f64,
        lattice_origin: Vec2,
        dt_s: f64,
    ) -> DensityModel {
        let res = params.resolution_m;
        let geom = RasterGeom::covering(hull, lattice_origin, res);
        let n = geom.nx as usize * geom.ny as usize;
        let mut sum = vec![0.0f64; n];
        let cut = params.cutoff_m();
        for h in grid_centres {
            let Some((r0, r1)) = geom.rows_in(h.y - cut, h.y + cut) else { continue };
            for iy in r0..=r1 {
                let dy = geom.cy(iy) - h.y;
                let w2 = cut * cut - dy * dy;
                if w2 < 0.0 {
                    continue;
                }
                let w = w2.sqrt();
                let Some((c0, c1)) = geom.cols_in(h.x - w, h.x + w) else { continue };
                for ix in c0..=c1 {
                    let dx = geom.cx(ix) - h.x;
                    sum[geom.index(ix, iy)] += params.gaussian(dx * dx + dy * dy);
                }
            }
        }
        let raster = RegionRaster::new(geom, hull.clone());
        let mut phi_hat = vec![0.0f64; n];
        for iy in 0..geom.ny {
            if let Some((c0, c1)) = region_row(&raster, iy) {
                for ix in c0..=c1 {
                    let i = geom.index(ix, iy);
                    phi_hat[i] = params.floor + params.gain * sum[i];
                }
            }
        }
        // Cells of the targeted squares (centres strictly inside a square; squares are whole cells).
        let mut target_cells = Vec::new();
        let d = grid_size_m / 2.0;
        for h in grid_centres {
            let (Some((r0, r1)), Some((c0, c1))) = (geom.rows_in(h.y - d, h.y + d), geom.cols_in(h.x - d, h.x + d))
            else {
                continue;
            };
            for iy in r0..=r1 {
                for ix in c0..=c1 {
                    let q = v2(geom.cx(ix), geom.cy(iy));
                    if (q.x - h.x).abs() < d && (q.y - h.y).abs() < d && phi_hat[geom.index(ix, iy)] > 0.0 {
                        target_cells.push(geom.index(ix, iy) as u32);
                    }
                }
            }
        }
        target_cells.sort_unstable();
        target_cells.dedup();
        let model_integral = target_cells.iter().map(|&c| phi_hat[c as usize]).sum::<f64>() * geom.cell_area();
        let recovery_rate_dt = params.recovery_rate_per_s * dt_s;
        let recovery = (0..RECOVERY_TABLE).map(|k| (-recovery_rate_dt * k as f64).exp()).collect();
        DensityModel {
            geom,
            hull: hull.clone(),
            raster,
            phi_hat,
            target_cells,
            model_integral,
            sense_factor: (-params.sensing_rate_per_s * dt_s).exp(),
            recovery,
            recovery_rate_dt,
            params: params.clone(),
        }
    }

    /// e^{−δ̄·n·dt}.
    #[inline]
    fn recovery_factor(&self, n: u64) -> f64 {
        if (n as usize) < self.recovery.len() {
            self.recovery[n as usize]
        } else {
            (-self.recovery_rate_dt * n as f64).exp()
        }
    }

    /// φ now of a cell that held `v` at step `last` and recovers toward `hat`.
    #[inline]
    fn lazy(&self, v: f64, last: u32, hat: f64, now: u64) -> f64 {
        let n = now - last as u64;
        if n == 0 {
            v
        } else {
            hat + (v - hat) * self.recovery_factor(n)
        }
    }

    pub fn params(&self) -> &DensityParams {
        &self.params
    }

    /// Number of raster cells inside the region.
    pub fn region_cells(&self) -> usize {
        self.phi_hat.iter().filter(|v| **v > 0.0).count()
    }
}

/// Columns of row `iy` whose centres lie inside the region hull.
#[inline]
pub fn region_row(raster: &RegionRaster, iy: i32) -> Option<(i32, i32)> {
    let (x0, x1) = raster.span_centre(iy)?;
    raster.geom.cols_in(x0, x1)
}

/// φ(q, t) of one region: starts at φ̂ and evolves by eq (6).
#[derive(Clone, Debug)]
pub struct DensityState {
    model: Arc<DensityModel>,
    /// φ of each cell at step `last[c]`.
    value: Vec<f64>,
    last: Vec<u32>,
    step: u64,
}

impl DensityState {
    /// φ(·, 0) = φ̂.
    pub fn new(model: Arc<DensityModel>) -> DensityState {
        let value = model.phi_hat.clone();
        let last = vec![0u32; value.len()];
        DensityState { model, value, last, step: 0 }
    }

    pub fn model(&self) -> &Arc<DensityModel> {
        &self.model
    }

    /// φ(·, `step`) = `values` (one per raster cell, clamped to [0, φ̂]; φ̂ where a value is missing
    /// or not finite): a state carried over from another partition (adaptive re-allocation).
    pub fn with_values(model: Arc<DensityModel>, values: &[f64], step: u64) -> DensityState {
        let value: Vec<f64> = model
            .phi_hat
            .iter()
            .enumerate()
            .map(|(i, &h)| values.get(i).copied().filter(|v| v.is_finite()).map_or(h, |v| v.clamp(0.0, h)))
            .collect();
        let at = step.min(u64::from(u32::MAX));
        let last = vec![at as u32; value.len()];
        DensityState { model, value, last, step: at }
    }

    /// The step index k of the current φ(·, k·dt).
    pub fn step_index(&self) -> u64 {
        self.step
    }

    /// φ of cell `i` now.
    #[inline]
    pub fn value(&self, i: usize) -> f64 {
        self.model.lazy(self.value[i], self.last[i], self.model.phi_hat[i], self.step)
    }

    /// The window of φ a robot at `p` with radius `r` needs (cells of its disc ∩ region).
    pub fn patch(&self, p: Vec2, r: f64) -> Patch {
        let mut out = Patch::default();
        self.patch_into(p, r, &mut out);
        out
    }

    /// [`Self::patch`] into a reused buffer (no allocation once it is large enough).
    pub fn patch_into(&self, p: Vec2, r: f64, out: &mut Patch) {
        let g = &self.model.geom;
        // Every cell the disc touches (the integral weighs partly covered ones).
        let (Some((r0, r1)), Some((c0, c1))) = (g.rows_touching(p.y - r, p.y + r), g.cols_touching(p.x - r, p.x + r))
        else {
            *out = Patch::default();
            return;
        };
        let width = (c1 - c0 + 1) as usize;
        let height = (r1 - r0 + 1) as usize;
        out.ix0 = c0;
        out.iy0 = r0;
        out.width = width as u32;
        out.height = height as u32;
        out.values.resize(width * height, 0.0);
        let m = &*self.model;
        let now = self.step;
        for iy in r0..=r1 {
            let line = &mut out.values[(iy - r0) as usize * width..(iy - r0 + 1) as usize * width];
            let Some((a, b)) = disc_region_row(&m.raster, p, r, iy) else {
                line.fill(0.0);
                continue;
            };
            let (a0, b0) = ((a - c0) as usize, (b - c0) as usize);
            line[..a0].fill(0.0);
            line[b0 + 1..].fill(0.0);
            let (i0, i1) = (g.index(a, iy), g.index(b, iy) + 1);
            let cells = self.value[i0..i1].iter().zip(&self.last[i0..i1]).zip(&m.phi_hat[i0..i1]);
            for (o, ((v, l), h)) in line[a0..=b0].iter_mut().zip(cells) {
                *o = m.lazy(*v, *l, *h, now);
            }
        }
    }

    /// Advances one step of eq (6): cells in ∪S_i decay, all others recover (lazily).
    /// `patches[k]` is sensor k's patch of this step (it holds φ(·, k) on its disc, so the
    /// decay need not re-evaluate the lazy recovery); a cell a patch lacks is evaluated here.
    pub fn step(&mut self, sensors: &[Sensor<'_>], patches: &[&Patch]) {
        let next = (self.step + 1) as u32;
        let model = self.model.clone();
        let g = model.geom;
        let s = model.sense_factor;
        for (k, sensor) in sensors.iter().enumerate() {
            let patch = patches.get(k).copied();
            for_each_sensing_row(&model.raster, sensor, |iy, a, b| {
                let (i0, i1) = (g.index(a, iy), g.index(b, iy) + 1);
                let from_patch = patch.and_then(|p| p.row(iy, a, b));
                let now = self.step;
                let vals = &mut self.value[i0..i1];
                let last = &mut self.last[i0..i1];
                let hat = &model.phi_hat[i0..i1];
                match from_patch {
                    Some(src) => {
                        for (((v, l), _), cur) in vals.iter_mut().zip(last.iter_mut()).zip(hat).zip(src) {
                            if *l != next {
                                *v = cur * s;
                                *l = next;
                            }
                        }
                    }
                    None => {
                        for ((v, l), h) in vals.iter_mut().zip(last.iter_mut()).zip(hat) {
                            if *l != next {
                                *v = model.lazy(*v, *l, *h, now) * s;
                                *l = next;
                            }
                        }
                    }
                }
            });
        }
        self.step += 1;
    }

    /// Advances `steps` steps of eq (6) in which no robot senses the region: every cell recovers
    /// toward φ̂ (lazily, so this costs nothing per cell). The same as `steps` calls of
    /// [`Self::step`] without sensors. Refused (false, nothing changes) past step `u32::MAX`,
    /// the range of the per-cell step counters.
    pub fn skip(&mut self, steps: u64) -> bool {
        match self.step.checked_add(steps) {
            Some(to) if to <= u64::from(u32::MAX) => {
                self.step = to;
                true
            }
            _ => false,
        }
    }

    /// (∫_{H^j} φ dq, ∫_{H^j} φ̂ dq) now.
    pub fn coverage_integrals(&self) -> (f64, f64) {
        let s: f64 = self.model.target_cells.iter().map(|&c| self.value(c as usize)).sum();
        (s * self.model.geom.cell_area(), self.model.model_integral)
    }

    /// φ of every raster cell now (0 outside the region), for figures and OccupancyGrid.
    pub fn snapshot(&self) -> Vec<f64> {
        (0..self.value.len()).map(|i| self.value(i)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> DensityParams {
        DensityParams {
            floor: 0.3,
            gain: 0.433,
            sigma_m: 0.5,
            sensing_rate_per_s: 2.5,
            recovery_rate_per_s: 0.06,
            resolution_m: 0.1,
        }
    }

    #[test]
    fn gaussian_at_multiples_of_sigma() {
        // The paper's benchmark values (Section V-A), independent of this code.
        let p = paper();
        let s = p.sigma_m;
        let expect = [0.607, 0.135, 0.011, 0.0003];
        for (k, e) in expect.iter().enumerate() {
            let d = (k + 1) as f64 * s;
            let v = p.gaussian(d * d);
            let tol = if k == 3 { 0.00005 } else { 0.0005 };
            assert!((v - e).abs() < tol, "at {}σ: {v} vs {e}", k + 1);
        }
    }

    #[test]
    fn gain_bounds_of_the_paper() {
        assert!((gain_bound(0.3, 0.25, 1.0) - 0.6991).abs() < 5e-5, "{}", gain_bound(0.3, 0.25, 1.0));
        assert!((gain_bound(0.3, 0.5, 1.0) - 0.4335).abs() < 5e-5, "{}", gain_bound(0.3, 0.5, 1.0));
    }

    #[test]
    fn model_maximum_of_a_dense_block() {
        // A 7×7 block of grids (Fig. 3b): with k = 0.433 the maximum stays just under 1,
        // with k = 0.45 it exceeds 1.
        let centres: Vec<Vec2> = (0..49).map(|i| v2((i % 7) as f64, (i / 7) as f64)).collect();
        let mut p = paper();
        let m = model_maximum(&p, &centres, 1.0);
        assert!(m < 1.0 && m > 0.99, "{m}");
        p.gain = 0.45;
        assert!(model_maximum(&p, &centres, 1.0) > 1.0);
        // A lone grid peaks at c_f + k.
        p.gain = 0.433;
        let m1 = model_maximum(&p, &[v2(3.0, 3.0)], 1.0);
        assert!((m1 - 0.733).abs() < 1e-12, "{m1}");
    }

    fn square_model(dt: f64) -> Arc<DensityModel> {
        // One grid at (0.5, 0.5) whose region is its own square [0,1]².
        let hull = ConvexPolygon::hull(&[v2(0., 0.), v2(1., 0.), v2(1., 1.), v2(0., 1.)]);
        Arc::new(DensityModel::new(&paper(), &hull, &[v2(0.5, 0.5)], 1.0, v2(0.0, 0.0), dt))
    }

    #[test]
    fn raster_of_a_unit_square() {
        let m = square_model(0.02);
        assert_eq!((m.geom.nx, m.geom.ny), (10, 10));
        assert_eq!(m.target_cells.len(), 100);
        assert_eq!(m.region_cells(), 100);
        // ∫ φ̂ over the square = c_f + k ∫ Gaussian; ∫_{[-½,½]²} e^{-r²/2σ²} = 2πσ² erf(1/(2√2 σ))².
        // With σ = 0.5: erf(1/√2) = 0.682689492, so 2π·0.25·0.4660649 = 0.7320931.
        let exact = 0.3 + 0.433 * 0.732_093_1;
        assert!((m.model_integral - exact).abs() < 2e-3, "{} vs {exact}", m.model_integral);
    }

    #[test]
    fn eq6_decay_and_recovery_are_exact() {
        let dt = 0.02;
        let m = square_model(dt);
        let mut st = DensityState::new(m.clone());
        let hat0 = m.phi_hat[0];
        // A robot at the centre with R = 2 covers the whole square for 10 steps.
        let sensor = Sensor { position: v2(0.5, 0.5), radius: 2.0, neighbours: &[] };
        for _ in 0..10 {
            st.step(std::slice::from_ref(&sensor), &[]);
        }
        let decayed = hat0 * (-2.5f64 * 0.2).exp();
        assert!((st.value(0) - decayed).abs() < 1e-12);
        // Then 100 steps unobserved: φ = φ̂ + (φ0 − φ̂)e^{−δ̄ t}.
        for _ in 0..100 {
            st.step(&[], &[]);
        }
        let rec = hat0 + (decayed - hat0) * (-0.06f64 * 2.0).exp();
        assert!((st.value(0) - rec).abs() < 1e-12, "{} vs {rec}", st.value(0));
        let (s, model) = st.coverage_integrals();
        assert!(s < model);
    }

    #[test]
    fn patch_holds_the_cells_the_disc_touches() {
        let m = square_model(0.02);
        let st = DensityState::new(m.clone());
        let p = st.patch(v2(0.0, 0.0), 0.3);
        // Disc of 0.3 m at the square's corner. Rows 0..2 lie wholly within the disc's y-range,
        // so each is evaluated on its centre line y_c: the cells of the square that the chord
        // x ∈ [0, √(R² − y_c²)] touches, i.e. ix·0.1 < √(0.09 − y_c²).
        let inside = p.values.iter().filter(|v| **v > 0.0).count();
        let mut expect = 0;
        for iy in 0..3 {
            let yc = 0.05 + iy as f64 * 0.1;
            let w = (0.09f64 - yc * yc).sqrt();
            expect += (0..10).filter(|ix| (*ix as f64) * 0.1 < w).count();
        }
        assert_eq!(expect, 3 + 3 + 2);
        assert_eq!(inside, expect);
        assert_eq!(p.get(0, 0), Some(m.phi_hat[0]));
    }
}
