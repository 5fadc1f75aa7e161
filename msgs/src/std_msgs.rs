//! `std_msgs`: Header and ColorRGBA.

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Time;
use crate::validate::{nested, Validate, ValidationError};

/// `std_msgs/msg/Header`: stamp and coordinate frame. 12 + `frame_id.len()` + 1 bytes (the string is
/// `u32` length, bytes, NUL), plus alignment padding before whatever follows.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Hash, Default)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Header { stamp, frame_id: frame_id.into() }
    }
}

impl Validate for Header {
    fn validate(&self) -> Result<(), ValidationError> {
        nested("stamp", self.stamp.validate())
    }
}

/// `std_msgs/msg/ColorRGBA`: four `float32` in 0..1. 16 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

impl ColorRGBA {
    pub const fn new(r: f32, g: f32, b: f32, a: f32) -> Self {
        ColorRGBA { r, g, b, a }
    }
}

crate::ros_message!(Header, "std_msgs", "Header");
crate::ros_message!(ColorRGBA, "std_msgs", "ColorRGBA");
