//! `rmw_dds_common`: what every ROS 2 participant announces on the DDS topic
//! `ros_discovery_info`: its nodes and the GIDs of their readers and writers.

use crate::{Validate, ValidationError};
use serde::{Deserialize, Serialize};
use std::fmt;

/// `rmw_dds_common/msg/Gid` (Jazzy: `char[16] data`): a DDS entity's GUID, the 12-byte
/// participant prefix then the 4-byte entity id.
#[derive(Serialize, Deserialize, Clone, Copy, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Gid {
    pub data: [u8; 16],
}

impl Gid {
    pub const fn new(data: [u8; 16]) -> Gid {
        Gid { data }
    }

    /// The 12-byte GUID prefix: the participant the entity belongs to.
    pub fn prefix(&self) -> [u8; 12] {
        let mut p = [0u8; 12];
        p.copy_from_slice(&self.data[..12]);
        p
    }
}

/// The hex string DDS tools print.
impl fmt::Display for Gid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.data.iter().try_for_each(|b| write!(f, "{b:02x}"))
    }
}

impl fmt::Debug for Gid {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Gid({self})")
    }
}

/// `rmw_dds_common/msg/NodeEntitiesInfo`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct NodeEntitiesInfo {
    pub node_namespace: String,
    pub node_name: String,
    pub reader_gid_seq: Vec<Gid>,
    pub writer_gid_seq: Vec<Gid>,
}

impl NodeEntitiesInfo {
    /// `/ns/name` as ROS prints it.
    pub fn fully_qualified_name(&self) -> String {
        let ns = self.node_namespace.trim_end_matches('/');
        format!("{ns}/{}", self.node_name)
    }
}

/// `rmw_dds_common/msg/ParticipantEntitiesInfo`, as published on `ros_discovery_info`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct ParticipantEntitiesInfo {
    pub gid: Gid,
    pub node_entities_info_seq: Vec<NodeEntitiesInfo>,
}

crate::ros_message!(Gid, "rmw_dds_common", "Gid");
crate::ros_message!(NodeEntitiesInfo, "rmw_dds_common", "NodeEntitiesInfo");
crate::ros_message!(ParticipantEntitiesInfo, "rmw_dds_common", "ParticipantEntitiesInfo");

/// The sizes are bounded by the DDS layer's sample limit; what the simulator's gate accepts of an
/// announcement (nodes per participant, writers per node) is checked there.
impl Validate for ParticipantEntitiesInfo {
    fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}
