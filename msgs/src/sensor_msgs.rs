//! `sensor_msgs`: only CompressedImage (part of `visualization_msgs/Marker`).

use serde::{Deserialize, Serialize};

use crate::std_msgs::Header;

/// `sensor_msgs/msg/CompressedImage`: an encoded image (`format` e.g. `"png"`, `"jpeg"`).
/// In a Marker it is normally left empty (12 + 1 header, 4 + 1 format, 4 data bytes).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Hash, Default)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

crate::ros_message!(CompressedImage, "sensor_msgs", "CompressedImage");
