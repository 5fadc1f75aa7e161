//! Regions Q^j: convex hull of the union of a cluster's grid squares. OWNER: layer-1 helper.

use crate::geom::{ConvexPolygon, Field, GridCell, Vec2};
use serde::{Deserialize, Serialize};

/// One region of the task allocation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Region {
    /// Indices into the targeted-grid list (M^j), ascending.
    pub grids: Vec<usize>,
    /// conv(∪ squares), counter-clockwise.
    pub hull: ConvexPolygon,
    /// A(Q^j) in m², exact.
    pub area: f64,
    /// c^j, exact area centroid.
    pub centroid: Vec2,
}

/// Builds the `l` regions from cluster labels (`labels[i]` for `targets[i]`).
pub fn build_regions(_field: &Field, _targets: &[GridCell], _labels: &[usize], _l: usize) -> Vec<Region> {
    todo!()
}
