//! `std_srvs`: the generic services Empty, Trigger and SetBool (Crazyswarm2's server offers e.g.
//! `/emergency` as Empty).
//!
//! A request or response without fields (Empty's, Trigger's request) is, as rosidl generates it, a
//! struct with the single `uint8 structure_needs_at_least_one_member` (one byte on the wire, 0 from
//! rclpy), so the CDR bytes match ROS's. The member is `#[serde(default)]`: ROS's JSON/YAML forms
//! (`ros2 service call … '{}'`) leave it out.

use serde::{Deserialize, Serialize};

use crate::validate::{at_most, Validate, ValidationError};

/// The longest `message` in bytes a valid Trigger or SetBool response holds: the text is
/// informational (an error message), so 4 KiB is plenty.
pub const MAX_MESSAGE_BYTES: usize = 4096;

/// `std_srvs/srv/Empty`: a call that carries nothing either way.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Empty;

/// `std_srvs/srv/Empty_Request`: no data (rosidl's placeholder byte). 1 byte.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct EmptyRequest {
    #[serde(default)]
    pub structure_needs_at_least_one_member: u8,
}

/// `std_srvs/srv/Empty_Response`: no data (rosidl's placeholder byte). 1 byte.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct EmptyResponse {
    #[serde(default)]
    pub structure_needs_at_least_one_member: u8,
}

/// `std_srvs/srv/Trigger`: an action without arguments that reports success and a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Trigger;

/// `std_srvs/srv/Trigger_Request`: no data (rosidl's placeholder byte). 1 byte.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct TriggerRequest {
    #[serde(default)]
    pub structure_needs_at_least_one_member: u8,
}

/// `std_srvs/srv/Trigger_Response`: whether it worked and why not. 1 + 4 + `message.len()` + 1
/// bytes (with padding before the string length).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Hash, Default)]
pub struct TriggerResponse {
    pub success: bool,
    pub message: String,
}

/// `std_srvs/srv/SetBool`: switch something on or off (e.g. a motor enable).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct SetBool;

/// `std_srvs/srv/SetBool_Request`: the value to set. 1 byte.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct SetBoolRequest {
    pub data: bool,
}

/// `std_srvs/srv/SetBool_Response`: same layout as [`TriggerResponse`].
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Hash, Default)]
pub struct SetBoolResponse {
    pub success: bool,
    pub message: String,
}

crate::ros_service!(Empty, "std_srvs", "Empty", EmptyRequest, EmptyResponse);
crate::ros_service!(Trigger, "std_srvs", "Trigger", TriggerRequest, TriggerResponse);
crate::ros_service!(SetBool, "std_srvs", "SetBool", SetBoolRequest, SetBoolResponse);

impl TriggerResponse {
    pub fn new(success: bool, message: impl Into<String>) -> Self {
        TriggerResponse { success, message: message.into() }
    }
}

impl SetBoolResponse {
    pub fn new(success: bool, message: impl Into<String>) -> Self {
        SetBoolResponse { success, message: message.into() }
    }
}

/// Nothing to check: any placeholder byte is accepted (rclpy sends 0).
impl Validate for EmptyRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

/// Nothing to check: any placeholder byte is accepted (rclpy sends 0).
impl Validate for EmptyResponse {
    fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

/// Nothing to check: any placeholder byte is accepted (rclpy sends 0).
impl Validate for TriggerRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

impl Validate for TriggerResponse {
    /// `message` of at most [`MAX_MESSAGE_BYTES`].
    fn validate(&self) -> Result<(), ValidationError> {
        at_most("message", MAX_MESSAGE_BYTES, self.message.len())
    }
}

/// Nothing to check: a `bool` is all it holds.
impl Validate for SetBoolRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

impl Validate for SetBoolResponse {
    /// `message` of at most [`MAX_MESSAGE_BYTES`].
    fn validate(&self) -> Result<(), ValidationError> {
        at_most("message", MAX_MESSAGE_BYTES, self.message.len())
    }
}
