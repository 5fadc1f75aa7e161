//! Targeted grids H: listed explicitly or generated from a seed (H^u uniform, H^c clustered).
//!
//! Both generators return distinct in-field grids sorted ascending (by `ix`, then `iy`), so a
//! target list is a canonical function of its seed and parameters.

use crate::error::{check, non_negative, positive};
use crate::geom::{Field, GridCell};
use crate::ConfigError;
use serde::{Deserialize, Serialize};

/// RNG stream of [`uniform_targets`].
const STREAM_UNIFORM: u64 = 11;
/// RNG stream of [`clustered_targets`].
const STREAM_CLUSTERED: u64 = 12;

/// Default seed of H^u (80 grids of the paper's field). The paper publishes no seeds: this
/// one, [`PAPER_CLUSTERED_SEED`] and [`PAPER_KMEANS_SEED`] were picked by a search
/// (`cargo run --release --example table3 -- search`: H^u seeds 0..200, H^c seeds 0..100,
/// K-means seeds 0..32) minimising Σ_ℓ squared relative error of the Table 3 totals. They give
/// H^u: 372.5, 349.5, 327, 311.5, 283.5, 269 and H^c: 393, 257.5, 197.5, 152, 150, 139.5 m²
/// for ℓ = 1..6 (paper: 377, 352.5, 324, 314, 284.5, 276.5 and 372, 261.5, 191.5, 152.5,
/// 151.5, 138).
pub const PAPER_UNIFORM_SEED: u64 = 178;
/// Default seed of H^c (see [`ClusteredSpec::paper`] and [`PAPER_UNIFORM_SEED`]).
pub const PAPER_CLUSTERED_SEED: u64 = 12;
/// Default K-means seed used with the two sets above for Table 3.
pub const PAPER_KMEANS_SEED: u64 = 28;

/// The paper's Table 3: total region area (m²) for ℓ = 1..6 on H^u and on H^c.
pub const PAPER_TABLE3_UNIFORM: [f64; 6] = [377.0, 352.5, 324.0, 314.0, 284.5, 276.5];
pub const PAPER_TABLE3_CLUSTERED: [f64; 6] = [372.0, 261.5, 191.5, 152.5, 151.5, 138.0];
/// The paper's Table 1: sensing radii R_i (m) of the homogeneous and heterogeneous teams.
pub const PAPER_RADII_HOMOGENEOUS: [f64; 6] = [2.11; 6];
pub const PAPER_RADII_HETEROGENEOUS: [f64; 6] = [2.39, 2.19, 1.78, 1.69, 2.11, 2.03];

/// Recipe for H^c: `count` grids clustered toward the field's four corners.
/// The paper gives no recipe; the one chosen is documented on [`clustered_targets`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClusteredSpec {
    pub count: usize,
    pub seed: u64,
    /// σ of the isotropic Gaussian pull toward each corner's cluster centre, in metres.
    pub spread_m: f64,
    /// Distance of each cluster centre from its field corner along both axes, in metres
    /// (0 puts the centre on the corner itself).
    pub corner_inset_m: f64,
}

impl ClusteredSpec {
    /// The defaults used for the paper's H^c (80 of the 400 grids): blobs centred 2 m inside
    /// each corner with σ = 2 m. Among σ ∈ 1.5..3 m and insets 0..3.5 m this pair had one of
    /// the lowest median Table 3 errors over 50 seeds × 8 K-means seeds, i.e. it matches the
    /// paper's shape without relying on a lucky seed.
    pub fn paper() -> Self {
        ClusteredSpec { count: 80, seed: PAPER_CLUSTERED_SEED, spread_m: 2.0, corner_inset_m: 2.0 }
    }

    /// Validates the recipe against the field; errors name `prefix.field`.
    pub fn validate(&self, field: &Field, prefix: &str) -> Result<(), ConfigError> {
        let (nx, ny) = field.grid_dims();
        let total = nx.max(0) as usize * ny.max(0) as usize;
        check(self.count >= 1, format!("{prefix}.count"), "must be >= 1")?;
        check(
            self.count <= total,
            format!("{prefix}.count"),
            format!("{} exceeds the field's {total} grids", self.count),
        )?;
        positive(self.spread_m, &format!("{prefix}.spread_m"))?;
        let inset = format!("{prefix}.corner_inset_m");
        non_negative(self.corner_inset_m, &inset)?;
        let half = 0.5 * (field.max.x - field.min.x).min(field.max.y - field.min.y);
        check(
            self.corner_inset_m <= half,
            inset,
            format!("{} m puts the cluster centres past the field's middle ({half} m)", self.corner_inset_m),
        )
    }
}

/// All grids of the field, row by row (`ix` outer, `iy` inner: ascending order).
fn all_cells(field: &Field) -> Vec<GridCell> {
    let (nx, ny) = field.grid_dims();
    (0..nx.max(0)).flat_map(|ix| (0..ny.max(0)).map(move |iy| GridCell { ix, iy })).collect()
}

/// `count` distinct grids drawn uniformly without replacement from the field (H^u).
///
/// A partial Fisher–Yates shuffle of the field's grids from `rng(seed, 11)`; the result is
/// sorted ascending. A `count` above the number of grids is clamped to it (config rejects it).
pub fn uniform_targets(field: &Field, count: usize, seed: u64) -> Vec<GridCell> {
    use rand::Rng;
    let mut cells = all_cells(field);
    let k = count.min(cells.len());
    let mut r = crate::rng::rng(seed, STREAM_UNIFORM);
    for i in 0..k {
        let j = r.random_range(i..cells.len());
        cells.swap(i, j);
    }
    cells.truncate(k);
    cells.sort();
    cells
}

/// `spec.count` distinct grids clustered toward the four corners (H^c).
///
/// Recipe (the paper gives none): each field corner has a cluster centre `corner_inset_m`
/// inside it along both axes. Every grid gets the weight
/// `w = exp(−d² / (2·spread_m²))`, with `d` the distance from its centre to the nearest
/// cluster centre, and `count` grids are drawn by weighted sampling without replacement
/// (Efraimidis–Spirakis, in log form: key = ln(−ln u) + d²/(2σ²), the `count` smallest keys
/// win, ties → lower grid). That is the same as drawing grids one at a time with probability
/// ∝ w among those not yet drawn, always yields exactly `count` distinct in-field grids, and
/// never loops. Randomness is `rng(seed, 12)`; the result is sorted ascending. A `count`
/// above the number of grids is clamped to it (config rejects it).
///
/// With [`ClusteredSpec::paper`] on the paper's field this gives four corner blobs of about
/// 20 grids (hulls ≈ 36–42 m² at ℓ = 4) whose K-means hull areas track Table 3's H^c column
/// (see [`PAPER_UNIFORM_SEED`] and the `table3` example).
pub fn clustered_targets(field: &Field, spec: &ClusteredSpec) -> Vec<GridCell> {
    use rand::Rng;
    let cells = all_cells(field);
    let k = spec.count.min(cells.len());
    let s = spec.corner_inset_m;
    let centres = [
        crate::v2(field.min.x + s, field.min.y + s),
        crate::v2(field.max.x - s, field.min.y + s),
        crate::v2(field.max.x - s, field.max.y - s),
        crate::v2(field.min.x + s, field.max.y - s),
    ];
    let two_var = 2.0 * spec.spread_m * spec.spread_m;
    let mut r = crate::rng::rng(spec.seed, STREAM_CLUSTERED);
    let mut keyed: Vec<(f64, usize)> = cells
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            let h = field.cell_centre(c);
            let d2 = centres.iter().map(|&q| (h - q).norm_squared()).fold(f64::INFINITY, f64::min);
            // u ∈ (0, 1): 1 − [0, 1) keeps ln(u) finite.
            let u: f64 = 1.0 - r.random::<f64>();
            let g = (-u.ln()).ln(); // −Gumbel noise; −∞ when u = 1 (always chosen first).
            (g + d2 / two_var, i)
        })
        .collect();
    keyed.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut out: Vec<GridCell> = keyed[..k].iter().map(|&(_, i)| cells[i]).collect();
    out.sort();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::v2;
    use std::collections::HashSet;

    fn paper_field() -> Field {
        Field { min: v2(-0.5, -0.5), max: v2(19.5, 19.5), grid_size: 1.0 }
    }

    fn assert_distinct_in_field(field: &Field, cells: &[GridCell], count: usize) {
        assert_eq!(cells.len(), count);
        let set: HashSet<_> = cells.iter().copied().collect();
        assert_eq!(set.len(), count, "duplicates");
        assert!(cells.iter().all(|c| field.contains_cell(*c)));
        assert!(cells.windows(2).all(|w| w[0] < w[1]), "not ascending");
    }

    #[test]
    fn uniform_is_distinct_deterministic_and_seed_dependent() {
        let f = paper_field();
        let a = uniform_targets(&f, 80, 7);
        assert_distinct_in_field(&f, &a, 80);
        assert_eq!(a, uniform_targets(&f, 80, 7));
        assert_ne!(a, uniform_targets(&f, 80, 8));
        // Taking every grid yields the whole field; too many is clamped.
        assert_eq!(uniform_targets(&f, 400, 1).len(), 400);
        assert_eq!(uniform_targets(&f, 500, 1).len(), 400);
        assert!(uniform_targets(&f, 0, 1).is_empty());
    }

    #[test]
    fn uniform_spreads_over_the_quadrants() {
        // Over many seeds each quadrant gets about a quarter of the grids.
        let f = paper_field();
        let mut q = [0usize; 4];
        for seed in 0..50 {
            for c in uniform_targets(&f, 80, seed) {
                q[(c.ix >= 10) as usize + 2 * (c.iy >= 10) as usize] += 1;
            }
        }
        for n in q {
            assert!((900..1100).contains(&n), "{q:?}");
        }
    }

    #[test]
    fn clustered_is_distinct_deterministic_and_near_corners() {
        let f = paper_field();
        let spec = ClusteredSpec::paper();
        let a = clustered_targets(&f, &spec);
        assert_distinct_in_field(&f, &a, 80);
        assert_eq!(a, clustered_targets(&f, &spec));
        assert_ne!(a, clustered_targets(&f, &ClusteredSpec { seed: 99, ..spec.clone() }));
        // Clustered toward the corners: few grids in the central 10 × 10 block, and every
        // quadrant holds a blob.
        let central = a.iter().filter(|c| (5..15).contains(&c.ix) && (5..15).contains(&c.iy)).count();
        assert!(central <= 8, "{central} grids in the centre");
        let mut q = [0usize; 4];
        for c in &a {
            q[(c.ix >= 10) as usize + 2 * (c.iy >= 10) as usize] += 1;
        }
        assert!(q.iter().all(|&n| n >= 12), "{q:?}");
    }

    #[test]
    fn clustered_handles_extremes() {
        let f = paper_field();
        // Tiny spread: the draw still finishes with exactly `count` grids.
        let tight = ClusteredSpec { count: 200, seed: 3, spread_m: 1e-3, corner_inset_m: 0.0 };
        assert_distinct_in_field(&f, &clustered_targets(&f, &tight), 200);
        let all = ClusteredSpec { count: 400, ..tight.clone() };
        assert_distinct_in_field(&f, &clustered_targets(&f, &all), 400);
        // With a tiny spread the four corner grids come first.
        let four = ClusteredSpec { count: 4, ..tight };
        let got = clustered_targets(&f, &four);
        let want = vec![
            GridCell { ix: 0, iy: 0 },
            GridCell { ix: 0, iy: 19 },
            GridCell { ix: 19, iy: 0 },
            GridCell { ix: 19, iy: 19 },
        ];
        assert_eq!(got, want);
    }

    #[test]
    fn validate_names_fields() {
        let f = paper_field();
        let ok = ClusteredSpec::paper();
        assert_eq!(ok.validate(&f, "t"), Ok(()));
        let field_of = |s: ClusteredSpec| s.validate(&f, "t.c").unwrap_err().field;
        assert_eq!(field_of(ClusteredSpec { count: 0, ..ok.clone() }), "t.c.count");
        assert_eq!(field_of(ClusteredSpec { count: 401, ..ok.clone() }), "t.c.count");
        assert!(ClusteredSpec { count: 400, ..ok.clone() }.validate(&f, "t").is_ok());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(field_of(ClusteredSpec { spread_m: bad, ..ok.clone() }), "t.c.spread_m");
        }
        for bad in [-0.1, f64::NAN, 10.5] {
            assert_eq!(field_of(ClusteredSpec { corner_inset_m: bad, ..ok.clone() }), "t.c.corner_inset_m");
        }
    }

    #[test]
    fn spec_rejects_unknown_fields() {
        let yaml = "count: 80\nseed: 1\nspread_m: 3.0\ncorner_inset_m: 1.0\n";
        let s: ClusteredSpec = serde_norway::from_str(yaml).unwrap();
        assert_eq!(s.spread_m, 3.0);
        assert!(serde_norway::from_str::<ClusteredSpec>(&format!("{yaml}spread: 2\n")).is_err());
    }
}
