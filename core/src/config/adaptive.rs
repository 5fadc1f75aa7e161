//! `adaptive:` of the config: online re-allocation and batteries (the runners are
//! [`crate::adaptive`] and [`crate::battery`]).

use crate::error::{check, positive};
use crate::ConfigError;
use serde::{Deserialize, Serialize};

/// `adaptive:` in the config. Everything is off by default (the paper's static framework).
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveConfig {
    #[serde(default)]
    pub reallocation: ReallocationConfig,
    /// Batteries and charging (`crate::battery`); off unless given.
    #[serde(default, skip_serializing_if = "super::battery::BatteryConfig::is_default")]
    pub battery: super::battery::BatteryConfig,
}

impl AdaptiveConfig {
    pub fn is_default(&self) -> bool {
        *self == AdaptiveConfig::default()
    }

    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        self.reallocation.validate(&format!("{prefix}.reallocation"))?;
        self.battery.validate(&format!("{prefix}.battery"))
    }
}

/// `adaptive.reallocation`: when a robot counts as lost or back, and how often layer 1 may re-run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReallocationConfig {
    /// Re-allocate online (the allocator node and `swarm adaptive`).
    pub enabled: bool,
    /// A member silent for longer than this is lost.
    pub lost_after_s: f64,
    /// A non-member heard for this long (no silence above `lost_after_s`) joins.
    pub rejoin_after_s: f64,
    /// Least time between two re-allocations.
    pub min_interval_s: f64,
}

impl Default for ReallocationConfig {
    fn default() -> Self {
        ReallocationConfig { enabled: false, lost_after_s: 3.0, rejoin_after_s: 5.0, min_interval_s: 2.0 }
    }
}

impl ReallocationConfig {
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        for (name, v) in [
            ("lost_after_s", self.lost_after_s),
            ("rejoin_after_s", self.rejoin_after_s),
            ("min_interval_s", self.min_interval_s),
        ] {
            positive(v, &format!("{prefix}.{name}"))?;
            check(v <= 86_400.0, format!("{prefix}.{name}"), format!("must be at most one day (86400 s), got {v}"))?;
        }
        Ok(())
    }
}
