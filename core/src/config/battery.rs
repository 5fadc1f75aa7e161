//! `adaptive.battery` of the config (the model and the return rule are [`crate::battery`]).

use crate::error::{check, non_negative, positive};
use crate::ConfigError;
use serde::{Deserialize, Serialize};

/// `adaptive.battery` in the config. Off by default (the paper ignores energy).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BatteryConfig {
    /// Batteries on (the headless runner; `swarm adaptive --battery` turns it on).
    pub enabled: bool,
    /// C, the usable capacity per robot.
    pub capacity_wh: f64,
    /// P_hover: drawn while flying, also when holding still.
    pub hover_power_w: f64,
    /// k_travel: energy per metre travelled, on top of hovering.
    pub travel_energy_j_per_m: f64,
    /// E_reserve / C: the margin the return rule keeps on top of the energy to fly home.
    pub reserve_fraction: f64,
    /// P_charge: charging power at the base.
    pub charge_power_w: f64,
    /// s: robot i of n starts with C · (1 − s·i/n).
    pub initial_spread_fraction: f64,
    /// r: a robot flying home lands once this close to its base.
    pub landing_radius_m: f64,
    /// The pack's nominal voltage: converts Wh to the Ah of `sensor_msgs/msg/BatteryState`.
    pub voltage_v: f64,
}

impl Default for BatteryConfig {
    /// Off; the values are those of experiment (e) (6 min of hovering per charge).
    fn default() -> Self {
        BatteryConfig {
            enabled: false,
            capacity_wh: 2.0,
            hover_power_w: 20.0,
            travel_energy_j_per_m: 5.0,
            reserve_fraction: 0.1,
            charge_power_w: 40.0,
            initial_spread_fraction: 0.9,
            landing_radius_m: 0.05,
            voltage_v: 11.1,
        }
    }
}

impl BatteryConfig {
    pub fn is_default(&self) -> bool {
        *self == BatteryConfig::default()
    }

    /// Every value finite and in range; errors name `"{prefix}.<field>"`.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let f = |n: &str| format!("{prefix}.{n}");
        positive(self.capacity_wh, &f("capacity_wh"))?;
        check(self.capacity_wh <= 1e6, f("capacity_wh"), format!("must be at most 1e6 Wh, got {}", self.capacity_wh))?;
        positive(self.hover_power_w, &f("hover_power_w"))?;
        non_negative(self.travel_energy_j_per_m, &f("travel_energy_j_per_m"))?;
        positive(self.charge_power_w, &f("charge_power_w"))?;
        positive(self.landing_radius_m, &f("landing_radius_m"))?;
        positive(self.voltage_v, &f("voltage_v"))?;
        check(
            self.landing_radius_m <= 1.0,
            f("landing_radius_m"),
            format!("must be at most 1 m, got {}", self.landing_radius_m),
        )?;
        let r = self.reserve_fraction;
        check(r.is_finite() && r > 0.0 && r < 1.0, f("reserve_fraction"), format!("must lie in (0, 1), got {r}"))?;
        let s = self.initial_spread_fraction;
        check(
            s.is_finite() && (0.0..1.0).contains(&s),
            f("initial_spread_fraction"),
            format!("must lie in [0, 1), got {s}"),
        )?;
        Ok(())
    }

    pub fn capacity_j(&self) -> f64 {
        self.capacity_wh * 3600.0
    }

    pub fn reserve_j(&self) -> f64 {
        self.reserve_fraction * self.capacity_j()
    }

    /// Robot `i` of `n` (0-based) at the start: C · (1 − s·i/n).
    pub fn initial_energy_j(&self, i: usize, n: usize) -> f64 {
        self.capacity_j() * (1.0 - self.initial_spread_fraction * i as f64 / n.max(1) as f64)
    }
}
