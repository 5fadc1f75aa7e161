//! Targeted grids H: listed explicitly or generated from a seed (H^u uniform, H^c clustered).
//! OWNER: layer-1 helper. Signatures are the contract; bodies to be written.

use crate::geom::{Field, GridCell};
use crate::ConfigError;
use serde::{Deserialize, Serialize};

/// Recipe for H^c: `count` grids clustered toward the field's four corners.
/// The paper gives no recipe; the one chosen is documented on [`clustered_targets`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClusteredSpec {
    pub count: usize,
    pub seed: u64,
    // Further recipe parameters (e.g. spread_m) are the helper's to choose, with units in names.
}

impl ClusteredSpec {
    /// Validates the recipe against the field; errors name `prefix.field`.
    pub fn validate(&self, _field: &Field, _prefix: &str) -> Result<(), ConfigError> {
        todo!()
    }
}

/// `count` distinct grids drawn uniformly without replacement from the field (H^u).
pub fn uniform_targets(_field: &Field, _count: usize, _seed: u64) -> Vec<GridCell> {
    todo!()
}

/// `spec.count` distinct grids clustered toward the four corners (H^c).
pub fn clustered_targets(_field: &Field, _spec: &ClusteredSpec) -> Vec<GridCell> {
    todo!()
}
