//! `sensor_msgs`: CompressedImage (part of `visualization_msgs/Marker`) and BatteryState.

use serde::{Deserialize, Serialize};

use crate::std_msgs::Header;
use crate::validate::{nested, Validate, ValidationError};

/// `sensor_msgs/msg/CompressedImage`: an encoded image (`format` e.g. `"png"`, `"jpeg"`).
/// In a Marker it is normally left empty (12 + 1 header, 4 + 1 format, 4 data bytes).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Hash, Default)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `sensor_msgs/msg/BatteryState` (Jazzy). Unmeasured floats are NaN, as the .msg says.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct BatteryState {
    pub header: Header,
    /// V (mandatory).
    pub voltage: f32,
    /// °C (NaN: unmeasured).
    pub temperature: f32,
    /// A, negative when discharging (NaN: unmeasured).
    pub current: f32,
    /// Ah now (NaN: unmeasured).
    pub charge: f32,
    /// Ah at the last full charge (NaN: unmeasured).
    pub capacity: f32,
    /// Ah by design (NaN: unmeasured).
    pub design_capacity: f32,
    /// 0..=1 (NaN: unmeasured).
    pub percentage: f32,
    pub power_supply_status: u8,
    pub power_supply_health: u8,
    pub power_supply_technology: u8,
    pub present: bool,
    pub cell_voltage: Vec<f32>,
    pub cell_temperature: Vec<f32>,
    pub location: String,
    pub serial_number: String,
}

impl BatteryState {
    pub const POWER_SUPPLY_STATUS_UNKNOWN: u8 = 0;
    pub const POWER_SUPPLY_STATUS_CHARGING: u8 = 1;
    pub const POWER_SUPPLY_STATUS_DISCHARGING: u8 = 2;
    pub const POWER_SUPPLY_STATUS_NOT_CHARGING: u8 = 3;
    pub const POWER_SUPPLY_STATUS_FULL: u8 = 4;
    pub const POWER_SUPPLY_HEALTH_UNKNOWN: u8 = 0;
    pub const POWER_SUPPLY_HEALTH_GOOD: u8 = 1;
    pub const POWER_SUPPLY_HEALTH_SAFETY_TIMER_EXPIRE: u8 = 8;
    pub const POWER_SUPPLY_TECHNOLOGY_UNKNOWN: u8 = 0;
    pub const POWER_SUPPLY_TECHNOLOGY_LIPO: u8 = 3;
    pub const POWER_SUPPLY_TECHNOLOGY_VRLA: u8 = 8;
}

impl Validate for BatteryState {
    /// The header's stamp; `voltage` not infinite; `percentage` NaN or in 0..=1; `charge`,
    /// `capacity`, `design_capacity` NaN or ≥ 0; status, health and technology among the
    /// .msg's constants.
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        let bad = |field: &str, detail: String| Err(ValidationError::OutOfRange { field: field.into(), detail });
        if self.voltage.is_infinite() {
            return Err(ValidationError::NotFinite { field: "voltage".into() });
        }
        if !(self.percentage.is_nan() || (0.0..=1.0).contains(&self.percentage)) {
            return bad("percentage", format!("{} is not NaN or in 0..=1", self.percentage));
        }
        for (name, v) in
            [("charge", self.charge), ("capacity", self.capacity), ("design_capacity", self.design_capacity)]
        {
            if !(v.is_nan() || (v.is_finite() && v >= 0.0)) {
                return bad(name, format!("{v} is not NaN or a finite number ≥ 0"));
            }
        }
        if self.power_supply_status > Self::POWER_SUPPLY_STATUS_FULL {
            return bad("power_supply_status", format!("{} is not one of 0..=4", self.power_supply_status));
        }
        if self.power_supply_health > Self::POWER_SUPPLY_HEALTH_SAFETY_TIMER_EXPIRE {
            return bad("power_supply_health", format!("{} is not one of 0..=8", self.power_supply_health));
        }
        if self.power_supply_technology > Self::POWER_SUPPLY_TECHNOLOGY_VRLA {
            return bad("power_supply_technology", format!("{} is not one of 0..=8", self.power_supply_technology));
        }
        Ok(())
    }
}

crate::ros_message!(CompressedImage, "sensor_msgs", "CompressedImage");
crate::ros_message!(BatteryState, "sensor_msgs", "BatteryState");
