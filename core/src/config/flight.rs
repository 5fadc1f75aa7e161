//! `flight` of the config: what a vehicle backend (the Crazyswarm2 bridge) needs beyond the
//! plane the paper plans in: altitudes, take-off and landing, the setpoint stream and the
//! safety monitors. Absent for a simulated field (`swarm_sim` ignores it).

use crate::error::{check, non_negative, positive};
use crate::ConfigError;
use serde::{Deserialize, Serialize};

/// `flight` in the config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightConfig {
    /// The lowest mission altitude (robot 1's).
    pub altitude_m: f64,
    /// Robots fly on `altitude_layers` layers this far apart: robot i (1-based) at
    /// `altitude_m + ((i − 1) mod altitude_layers) · altitude_step_m`, so that two robots that
    /// cross during take-off or landing (where no controller keeps them apart) are at different
    /// heights.
    pub altitude_step_m: f64,
    pub altitude_layers: usize,
    /// Climb from the ground to the mission altitude in this time (a smooth position ramp).
    pub takeoff_duration_s: f64,
    /// Descend from the mission altitude to the ground in this time.
    pub land_duration_s: f64,
    /// A robot within this of its altitude (vertically) has taken off.
    pub altitude_tolerance_m: f64,
    /// A robot not within the tolerance this long after its climb ended is reported and left
    /// out of the mission (it lands).
    pub altitude_timeout_s: f64,
    /// Setpoints per second to every flying robot (the Crazyflie firmware levels a robot 500 ms
    /// and stops it 2000 ms after its last streamed setpoint).
    pub setpoint_rate_hz: f64,
    /// The reference position never runs further than this ahead of the measured one.
    pub leash_m: f64,
    /// Geofence: the field grown by this margin; a robot outside hovers, then lands.
    pub geofence_margin_m: f64,
    /// Geofence ceiling.
    pub max_altitude_m: f64,
    /// A robot whose pose is older than this hovers, then lands.
    pub pose_timeout_s: f64,
    /// A robot that hovers for a safety reason (stale pose, geofence, no command) lands after
    /// this long.
    pub hover_before_land_s: f64,
    /// The yaw every setpoint holds, rad.
    pub yaw_rad: f64,
}

impl Default for FlightConfig {
    /// A small indoor arena with Crazyflies.
    fn default() -> Self {
        FlightConfig {
            altitude_m: 0.5,
            altitude_step_m: 0.25,
            altitude_layers: 3,
            takeoff_duration_s: 2.5,
            land_duration_s: 2.5,
            altitude_tolerance_m: 0.1,
            altitude_timeout_s: 3.0,
            setpoint_rate_hz: 50.0,
            leash_m: 0.2,
            geofence_margin_m: 0.3,
            max_altitude_m: 2.0,
            pose_timeout_s: 0.5,
            hover_before_land_s: 1.0,
            yaw_rad: 0.0,
        }
    }
}

impl FlightConfig {
    /// Robot `i`'s (0-based) mission altitude.
    pub fn altitude_of(&self, i: usize) -> f64 {
        self.altitude_m + (i % self.altitude_layers.max(1)) as f64 * self.altitude_step_m
    }

    /// Every value finite and in range; errors name `"{prefix}.<field>"`.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let f = |n: &str| format!("{prefix}.{n}");
        positive(self.altitude_m, &f("altitude_m"))?;
        non_negative(self.altitude_step_m, &f("altitude_step_m"))?;
        check(
            (1..=16).contains(&self.altitude_layers),
            f("altitude_layers"),
            format!("must be 1 to 16, got {}", self.altitude_layers),
        )?;
        positive(self.takeoff_duration_s, &f("takeoff_duration_s"))?;
        positive(self.land_duration_s, &f("land_duration_s"))?;
        positive(self.altitude_tolerance_m, &f("altitude_tolerance_m"))?;
        positive(self.altitude_timeout_s, &f("altitude_timeout_s"))?;
        positive(self.setpoint_rate_hz, &f("setpoint_rate_hz"))?;
        check(
            (10.0..=1000.0).contains(&self.setpoint_rate_hz),
            f("setpoint_rate_hz"),
            format!(
                "must be 10 to 1000 Hz (the firmware levels a robot 500 ms after its last setpoint), got {}",
                self.setpoint_rate_hz
            ),
        )?;
        positive(self.leash_m, &f("leash_m"))?;
        non_negative(self.geofence_margin_m, &f("geofence_margin_m"))?;
        positive(self.pose_timeout_s, &f("pose_timeout_s"))?;
        non_negative(self.hover_before_land_s, &f("hover_before_land_s"))?;
        check(self.yaw_rad.is_finite(), f("yaw_rad"), format!("must be a finite number, got {}", self.yaw_rad))?;
        let top = self.altitude_of(self.altitude_layers.saturating_sub(1));
        positive(self.max_altitude_m, &f("max_altitude_m"))?;
        check(
            top < self.max_altitude_m,
            f("max_altitude_m"),
            format!("must exceed the highest mission altitude {top} m, got {}", self.max_altitude_m),
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn altitudes_cycle_through_the_layers() {
        let f = FlightConfig::default();
        let a: Vec<f64> = (0..5).map(|i| f.altitude_of(i)).collect();
        assert_eq!(a, vec![0.5, 0.75, 1.0, 0.5, 0.75]);
    }

    #[test]
    fn a_bad_value_names_its_field() {
        let mut f = FlightConfig { setpoint_rate_hz: 5.0, ..FlightConfig::default() };
        let e = f.validate("flight").unwrap_err().to_string();
        assert!(e.contains("flight.setpoint_rate_hz"), "{e}");
        f = FlightConfig { max_altitude_m: 0.9, ..FlightConfig::default() };
        let e = f.validate("flight").unwrap_err().to_string();
        assert!(e.contains("flight.max_altitude_m") && e.contains("1 m"), "{e}");
        f = FlightConfig { altitude_m: f64::NAN, ..FlightConfig::default() };
        assert!(f.validate("flight").unwrap_err().to_string().contains("flight.altitude_m"));
        assert!(FlightConfig::default().validate("flight").is_ok());
    }
}
