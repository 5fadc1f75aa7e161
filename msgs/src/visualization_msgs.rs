//! `visualization_msgs`: Marker and MarkerArray for RViz, in the Jazzy layout (with texture, UV
//! coordinates and mesh file fields).

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Duration;
use crate::geometry_msgs::{Point, Pose, Vector3};
use crate::sensor_msgs::CompressedImage;
use crate::std_msgs::{ColorRGBA, Header};

/// `visualization_msgs/msg/UVCoordinate`: texture coordinate. 8 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`: an embedded mesh file (name decides the format).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Eq, Hash, Default)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker`: one RViz marker.
///
/// Size: about 220 bytes + `ns`, `text` and the frame ids, + 24 bytes per point and 16 per colour
/// (the golden TEXT_VIEW_FACING marker is 249 bytes).
/// A LINE_STRIP hull of 60 points is ~1.7 KB.
///
/// `Default` is all zero / empty like rclpy's `Marker()` (ARROW, ADD, identity orientation).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    /// The `.msg` field `type` (one of [`Marker::ARROW`]..[`Marker::ARROW_STRIP`]).
    #[serde(rename = "type")]
    pub marker_type: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    /// Zero: forever.
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const ARROW: i32 = 0;
    pub const CUBE: i32 = 1;
    pub const SPHERE: i32 = 2;
    pub const CYLINDER: i32 = 3;
    pub const LINE_STRIP: i32 = 4;
    pub const LINE_LIST: i32 = 5;
    pub const CUBE_LIST: i32 = 6;
    pub const SPHERE_LIST: i32 = 7;
    pub const POINTS: i32 = 8;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const MESH_RESOURCE: i32 = 10;
    pub const TRIANGLE_LIST: i32 = 11;
    pub const ARROW_STRIP: i32 = 12;

    pub const ADD: i32 = 0;
    pub const MODIFY: i32 = 0;
    pub const DELETE: i32 = 2;
    pub const DELETEALL: i32 = 3;

    /// A marker that deletes every marker (of `ns`, or all if `ns` is empty) on the receiver.
    pub fn delete_all(header: Header, ns: impl Into<String>) -> Self {
        Marker { header, ns: ns.into(), action: Marker::DELETEALL, ..Default::default() }
    }
}

/// `visualization_msgs/msg/MarkerArray`: several markers in one sample.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

crate::ros_message!(UVCoordinate, "visualization_msgs", "UVCoordinate");
crate::ros_message!(MeshFile, "visualization_msgs", "MeshFile");
crate::ros_message!(Marker, "visualization_msgs", "Marker");
crate::ros_message!(MarkerArray, "visualization_msgs", "MarkerArray");
