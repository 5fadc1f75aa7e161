//! `nav_msgs`: MapMetaData and OccupancyGrid (e.g. to show a region raster in RViz).

use serde::{Deserialize, Serialize};

use crate::builtin_interfaces::Time;
use crate::geometry_msgs::Pose;
use crate::std_msgs::Header;
use crate::Validate;

/// `nav_msgs/msg/MapMetaData`: grid geometry. 80 bytes.
///
/// `origin` is the pose of cell (0,0)'s lower-left corner in the header's frame; `resolution` is
/// metres per cell.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct MapMetaData {
    pub map_load_time: Time,
    pub resolution: f32,
    pub width: u32,
    pub height: u32,
    pub origin: Pose,
}

/// `nav_msgs/msg/OccupancyGrid`: row-major `int8` cells, 0..100 occupancy probability, -1 unknown.
/// About 100 + `width * height` bytes: a 200×200 grid is ~40 KB.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct OccupancyGrid {
    pub header: Header,
    pub info: MapMetaData,
    pub data: Vec<i8>,
}

crate::ros_message!(MapMetaData, "nav_msgs", "MapMetaData");
crate::ros_message!(OccupancyGrid, "nav_msgs", "OccupancyGrid");

/// Finite geometry, a valid stamp, and one cell per `width × height`.
impl Validate for OccupancyGrid {
    fn validate(&self) -> Result<(), crate::ValidationError> {
        use crate::validate::{finite, nested, same_len};
        nested("header", self.header.validate())?;
        finite("info.resolution", f64::from(self.info.resolution))?;
        nested("info.origin", self.info.origin.validate())?;
        same_len("data", self.info.width as usize * self.info.height as usize, self.data.len())
    }
}
