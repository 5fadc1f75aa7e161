//! K-means exactly as Section IV-A. OWNER: layer-1 helper.

use crate::geom::{Field, Vec2};

/// Result of clustering: `labels[i]` is the cluster of point i, in `0..l`.
#[derive(Clone, Debug, PartialEq)]
pub struct KMeans {
    pub labels: Vec<usize>,
    pub centroids: Vec<Vec2>,
    pub iterations: usize,
}

/// Clusters `points` into `l` groups: initial centroids uniformly random inside `field` from
/// `seed`; assign to nearest (ties → lower index); update by means; repeat until the
/// assignment no longer changes. An empty cluster is handled deterministically (documented
/// on the implementation) so every cluster ends non-empty. Requires 1 ≤ l ≤ points.len().
pub fn kmeans(_points: &[Vec2], _l: usize, _field: &Field, _seed: u64) -> KMeans {
    todo!()
}
