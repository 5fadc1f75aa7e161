//! `crazyflie_interfaces` (Crazyswarm2): the messages and services of the Crazyflie backend: full-state
//! setpoints, the vehicle status, and the high-level commander's takeoff, land and
//! notify-setpoints-stop services.
//!
//! Definitions: Crazyswarm2 commit f6154e2 (`ros/crazyflie_interfaces/` holds the copies).
//! `group_mask` selects the Crazyflie groups a broadcast command addresses; 0 means all.

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Duration;
use crate::geometry_msgs::{Pose, Twist, Vector3};
use crate::std_msgs::Header;
use crate::validate::{finite, nested, non_negative, Validate, ValidationError};

/// `crazyflie_interfaces/msg/FullState`: a full-state setpoint (position, attitude, velocities and
/// acceleration) for the Crazyflie's controller, sent to `/<cf>/cmd_full_state`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct FullState {
    pub header: Header,
    pub pose: Pose,
    pub twist: Twist,
    /// Acceleration, m/s².
    pub acc: Vector3,
}

/// `crazyflie_interfaces/msg/Status`: a Crazyflie's periodic status (supervisor state, battery,
/// radio link), from `/<cf>/status`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Status {
    pub header: Header,
    /// Bitfield of `SUPERVISOR_INFO_*`.
    pub supervisor_info: u16,
    /// Internal battery voltage, V.
    pub battery_voltage: f32,
    /// One of `PM_STATE_*`.
    pub pm_state: u8,
    /// Latest radio signal strength indicator, dBm.
    pub rssi: u8,
    /// Broadcast packets received during the last period.
    pub num_rx_broadcast: u32,
    /// Broadcast packets sent during the last period.
    pub num_tx_broadcast: u32,
    /// Unicast packets received during the last period.
    pub num_rx_unicast: u32,
    /// Unicast packets sent during the last period.
    pub num_tx_unicast: u32,
    /// Latency of unicast packets, ms.
    pub latency_unicast: u16,
}

impl Status {
    pub const SUPERVISOR_INFO_CAN_BE_ARMED: u16 = 1;
    pub const SUPERVISOR_INFO_IS_ARMED: u16 = 2;
    pub const SUPERVISOR_INFO_AUTO_ARM: u16 = 4;
    pub const SUPERVISOR_INFO_CAN_FLY: u16 = 8;
    pub const SUPERVISOR_INFO_IS_FLYING: u16 = 16;
    pub const SUPERVISOR_INFO_IS_TUMBLED: u16 = 32;
    pub const SUPERVISOR_INFO_IS_LOCKED: u16 = 64;

    pub const PM_STATE_BATTERY: u8 = 0;
    pub const PM_STATE_CHARGING: u8 = 1;
    pub const PM_STATE_CHARGED: u8 = 2;
    pub const PM_STATE_LOW_POWER: u8 = 3;
    pub const PM_STATE_SHUTDOWN: u8 = 4;

    /// Whether every bit of `flag` (a `SUPERVISOR_INFO_*`) is set.
    pub fn supervisor(&self, flag: u16) -> bool {
        self.supervisor_info & flag == flag
    }
}

/// `crazyflie_interfaces/srv/NotifySetpointsStop`: tells the firmware that low-level (streamed)
/// setpoints end, so the high-level commander may take over after `remain_valid_millisecs`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct NotifySetpointsStop;

/// `crazyflie_interfaces/srv/NotifySetpointsStop_Request`. 8 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct NotifySetpointsStopRequest {
    pub group_mask: u8,
    /// How long the last streamed setpoint stays valid, ms.
    pub remain_valid_millisecs: u32,
}

/// `crazyflie_interfaces/srv/NotifySetpointsStop_Response`: no data (rosidl's placeholder byte).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct NotifySetpointsStopResponse {
    #[serde(default)]
    pub structure_needs_at_least_one_member: u8,
}

/// `crazyflie_interfaces/srv/Takeoff`: climb to `height` in `duration` (high-level commander).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Takeoff;

/// `crazyflie_interfaces/srv/Takeoff_Request`. 16 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct TakeoffRequest {
    pub group_mask: u8,
    /// Target height, m.
    pub height: f32,
    pub duration: Duration,
}

/// `crazyflie_interfaces/srv/Takeoff_Response`: no data (rosidl's placeholder byte).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct TakeoffResponse {
    #[serde(default)]
    pub structure_needs_at_least_one_member: u8,
}

/// `crazyflie_interfaces/srv/Land`: descend to `height` in `duration` and stop the motors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Land;

/// `crazyflie_interfaces/srv/Land_Request`: same layout as [`TakeoffRequest`]. 16 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct LandRequest {
    pub group_mask: u8,
    /// Target height, m.
    pub height: f32,
    pub duration: Duration,
}

/// `crazyflie_interfaces/srv/Land_Response`: no data (rosidl's placeholder byte).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct LandResponse {
    #[serde(default)]
    pub structure_needs_at_least_one_member: u8,
}

crate::ros_message!(FullState, "crazyflie_interfaces", "FullState");
crate::ros_message!(Status, "crazyflie_interfaces", "Status");
crate::ros_service!(
    NotifySetpointsStop,
    "crazyflie_interfaces",
    "NotifySetpointsStop",
    NotifySetpointsStopRequest,
    NotifySetpointsStopResponse
);
crate::ros_service!(Takeoff, "crazyflie_interfaces", "Takeoff", TakeoffRequest, TakeoffResponse);
crate::ros_service!(Land, "crazyflie_interfaces", "Land", LandRequest, LandResponse);

impl Validate for FullState {
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        nested("pose", self.pose.validate())?;
        nested("twist", self.twist.validate())?;
        nested("acc", self.acc.validate())
    }
}

impl Validate for Status {
    /// Valid stamp and finite battery voltage; unknown supervisor bits or power states (a newer
    /// firmware's) are accepted.
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        finite("battery_voltage", self.battery_voltage as f64)
    }
}

/// Checks the `height` and `duration` of a takeoff or land request.
fn height_and_duration(height: f32, duration: &Duration) -> Result<(), ValidationError> {
    non_negative("height", height as f64)?;
    nested("duration", duration.validate())?;
    if duration.sec < 0 {
        return Err(ValidationError::OutOfRange {
            field: "duration.sec".to_owned(),
            detail: format!("{} is negative", duration.sec),
        });
    }
    Ok(())
}

impl Validate for TakeoffRequest {
    /// Finite, non-negative `height`; normalised, non-negative `duration`.
    fn validate(&self) -> Result<(), ValidationError> {
        height_and_duration(self.height, &self.duration)
    }
}

impl Validate for LandRequest {
    /// Finite, non-negative `height`; normalised, non-negative `duration`.
    fn validate(&self) -> Result<(), ValidationError> {
        height_and_duration(self.height, &self.duration)
    }
}

/// Nothing to check: any mask and validity time are meaningful.
impl Validate for NotifySetpointsStopRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

macro_rules! nothing_to_check {
    ($($ty:ty),*) => {
        $(
            /// Nothing to check: any placeholder byte is accepted (rclpy sends 0).
            impl Validate for $ty {
                fn validate(&self) -> Result<(), ValidationError> {
                    Ok(())
                }
            }
        )*
    };
}
nothing_to_check!(NotifySetpointsStopResponse, TakeoffResponse, LandResponse);
