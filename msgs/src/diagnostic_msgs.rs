//! `diagnostic_msgs`: KeyValue, DiagnosticStatus and DiagnosticArray, for `/diagnostics` (the
//! standard health topic `ros2 topic echo`, rqt_robot_monitor and rclpy scripts read; our own
//! message types cannot be decoded by tools without the generated interface package).

use serde::{Deserialize, Serialize};

use crate::std_msgs::Header;
use crate::validate::{nested, Validate, ValidationError};

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Default)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}

impl KeyValue {
    pub fn new(key: impl Into<String>, value: impl ToString) -> Self {
        KeyValue { key: key.into(), value: value.to_string() }
    }
}

/// `diagnostic_msgs/msg/DiagnosticStatus`: `byte level` (an octet: [`DiagnosticStatus::OK`] …),
/// name, message, hardware_id, values.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Default)]
pub struct DiagnosticStatus {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Default)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

impl Validate for DiagnosticStatus {
    fn validate(&self) -> Result<(), ValidationError> {
        if self.level > Self::STALE {
            return Err(ValidationError::OutOfRange {
                field: "level".into(),
                detail: format!("{} is not OK/WARN/ERROR/STALE (0..=3)", self.level),
            });
        }
        Ok(())
    }
}

impl Validate for DiagnosticArray {
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        for (i, s) in self.status.iter().enumerate() {
            nested(&format!("status[{i}]"), s.validate())?;
        }
        Ok(())
    }
}

crate::ros_message!(KeyValue, "diagnostic_msgs", "KeyValue");
crate::ros_message!(DiagnosticStatus, "diagnostic_msgs", "DiagnosticStatus");
crate::ros_message!(DiagnosticArray, "diagnostic_msgs", "DiagnosticArray");
