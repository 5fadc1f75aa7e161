//! Serde mirrors of the ROS 2 (Jazzy) messages coverage-swarm puts on the wire.
//!
//! Every struct lists its fields in exactly the order of the `.msg` definition, because CDR is
//! positional: the field order *is* the wire format. Field names follow the `.msg` names too (the one
//! exception is `visualization_msgs/Marker::type`, spelled `marker_type` in Rust and renamed back to
//! `type` for serde), so the same structs can also read JSON or YAML written by ROS tooling.
//!
//! Modules mirror ROS packages: [`builtin_interfaces`], [`std_msgs`], [`geometry_msgs`],
//! [`rosgraph_msgs`], [`rmw_dds_common`], [`nav_msgs`], [`sensor_msgs`], [`visualization_msgs`],
//! [`tf2_msgs`], [`std_srvs`], Crazyswarm2's [`crazyflie_interfaces`] (the Crazyflie backend's
//! messages and services), and the project's own
//! [`coverage_swarm_msgs`] (whose `.msg` files live in this crate's `msg/` folder as a buildable
//! rosidl package).
//!
//! Each message implements [`RosMessage`], which carries the ROS package and type name that
//! ros2-client's `MessageTypeName::new(M::PACKAGE, M::NAME)` needs. This crate depends on serde only;
//! it does not depend on ros2-client.
//!
//! Each service (a marker type such as [`std_srvs::Trigger`]) implements [`RosService`], which names
//! its plain serde `Request` and `Response` structs and carries the package and type name that
//! ros2-client's `ServiceTypeName::new(S::PACKAGE, S::NAME)` needs.
//!
//! Messages received from the network can be checked with [`Validate::validate`] before use.
//!
//! Wire format reminder (XCDR1 / "plain CDR", what ROS 2 Jazzy with Fast DDS and RustDDS use): every
//! primitive is aligned to its own size (max 8) counted from the start of the payload (after the 4-byte
//! encapsulation header `00 01 00 00` for little-endian); strings are `u32` length including a NUL,
//! the bytes, then the NUL; sequences are a `u32` element count followed by the elements; structs
//! add no alignment of their own; `bool` is one byte.

pub mod builtin_interfaces;
pub mod coverage_swarm_msgs;
pub mod crazyflie_interfaces;
pub mod diagnostic_msgs;
pub mod geometry_msgs;
pub mod nav_msgs;
pub mod rmw_dds_common;
pub mod rosgraph_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod std_srvs;
pub mod tf2_msgs;
pub mod type_hash;
pub mod visualization_msgs;

pub(crate) mod validate;

pub use validate::{Validate, ValidationError};

/// A ROS 2 message type: its package and type name.
///
/// `TYPE_NAME` is the full DDS-side ROS name, e.g. `"geometry_msgs/msg/PoseStamped"`; ros2-client
/// wants the parts: `MessageTypeName::new(M::PACKAGE, M::NAME)`.
pub trait RosMessage {
    /// ROS package, e.g. `"geometry_msgs"`.
    const PACKAGE: &'static str;
    /// Type name inside the package, e.g. `"PoseStamped"`.
    const NAME: &'static str;
    /// `"<PACKAGE>/msg/<NAME>"`.
    const TYPE_NAME: &'static str;
}

/// Implements [`RosMessage`] for a type.
macro_rules! ros_message {
    ($ty:ty, $pkg:literal, $name:literal) => {
        impl $crate::RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const TYPE_NAME: &'static str = concat!($pkg, "/msg/", $name);
        }
    };
}
pub(crate) use ros_message;

/// A ROS 2 service type: its package, type name, and request and response structs.
///
/// `TYPE_NAME` is e.g. `"std_srvs/srv/Trigger"`; the request and response travel as the messages
/// `REQUEST_TYPE_NAME` (`"std_srvs/srv/Trigger_Request"`) and `RESPONSE_TYPE_NAME`. ros2-client
/// wants `ServiceTypeName::new(S::PACKAGE, S::NAME)` and the two structs as type parameters of
/// `Node::create_client` / `create_server`.
pub trait RosService {
    /// ROS package, e.g. `"std_srvs"`.
    const PACKAGE: &'static str;
    /// Service name inside the package, e.g. `"Trigger"`.
    const NAME: &'static str;
    /// `"<PACKAGE>/srv/<NAME>"`.
    const TYPE_NAME: &'static str;
    /// `"<PACKAGE>/srv/<NAME>_Request"`.
    const REQUEST_TYPE_NAME: &'static str;
    /// `"<PACKAGE>/srv/<NAME>_Response"`.
    const RESPONSE_TYPE_NAME: &'static str;
    /// What the client sends.
    type Request: serde::Serialize + serde::de::DeserializeOwned + Clone + Default;
    /// What the server answers.
    type Response: serde::Serialize + serde::de::DeserializeOwned + Clone + Default;
}

/// Implements [`RosService`] for a marker type.
macro_rules! ros_service {
    ($ty:ty, $pkg:literal, $name:literal, $req:ty, $rep:ty) => {
        impl $crate::RosService for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const TYPE_NAME: &'static str = concat!($pkg, "/srv/", $name);
            const REQUEST_TYPE_NAME: &'static str = concat!($pkg, "/srv/", $name, "_Request");
            const RESPONSE_TYPE_NAME: &'static str = concat!($pkg, "/srv/", $name, "_Response");
            type Request = $req;
            type Response = $rep;
        }
    };
}
pub(crate) use ros_service;
