//! `tf2_msgs`: TFMessage, the message on `/tf` and `/tf_static` (a batch of transforms).
//!
//! A simulator on the network (Crazyswarm2's) publishes the vehicles' poses this way, so a received
//! TFMessage is untrusted input: [`TFMessage::validate`] bounds the number of transforms and the
//! frame-name lengths as well as checking the numbers.

use serde::{Deserialize, Serialize};

use crate::geometry_msgs::TransformStamped;
use crate::validate::{at_most, nested, Validate, ValidationError};

/// The most transforms a valid [`TFMessage`] holds. A swarm publishes one per vehicle (plus a few
/// fixed frames); 1024 leaves ample room and keeps a hostile message's cost per check bounded.
pub const MAX_TRANSFORMS: usize = 1024;

/// The longest frame name (`header.frame_id`, `child_frame_id`) in bytes a valid [`TFMessage`]
/// holds. Frame names are short identifiers such as `world` or `cf231`.
pub const MAX_FRAME_ID_BYTES: usize = 256;

/// `tf2_msgs/msg/TFMessage`: transforms, each with its own header. 4-byte count, then per transform
/// a header, the child frame name and 56 bytes of transform (with alignment padding).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct TFMessage {
    pub transforms: Vec<TransformStamped>,
}

crate::ros_message!(TFMessage, "tf2_msgs", "TFMessage");

impl Validate for TFMessage {
    /// At most [`MAX_TRANSFORMS`] transforms, frame names of at most [`MAX_FRAME_ID_BYTES`], and
    /// each transform valid.
    fn validate(&self) -> Result<(), ValidationError> {
        at_most("transforms", MAX_TRANSFORMS, self.transforms.len())?;
        for (i, t) in self.transforms.iter().enumerate() {
            let field = format!("transforms[{i}]");
            nested(&field, at_most("header.frame_id", MAX_FRAME_ID_BYTES, t.header.frame_id.len()))?;
            nested(&field, at_most("child_frame_id", MAX_FRAME_ID_BYTES, t.child_frame_id.len()))?;
            nested(&field, t.validate())?;
        }
        Ok(())
    }
}
