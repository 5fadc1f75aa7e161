//! `rosgraph_msgs`: Clock, the message on `/clock` for simulated time.
//!
//! Note (measured): ros2-client 0.12.1's own sim-time support subscribes `/clock` with the wrong type
//! (`builtin_interfaces/msg/Time`); publish and subscribe this type yourself.

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Time;
use crate::{Validate, ValidationError};

/// `rosgraph_msgs/msg/Clock`: the current simulated time. 8 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub struct Clock {
    pub clock: Time,
}

crate::ros_message!(Clock, "rosgraph_msgs", "Clock");

impl Validate for Clock {
    fn validate(&self) -> Result<(), ValidationError> {
        self.clock.validate()
    }
}
