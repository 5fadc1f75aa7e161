//! `geometry_msgs`: points, poses, twists, polygons, transforms.

use serde::{Deserialize, Serialize};

use crate::std_msgs::Header;
use crate::validate::{finite, nested, Validate, ValidationError};

/// `geometry_msgs/msg/Point`: a position, `float64` x/y/z. 24 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/msg/Point32`: a position in `float32` (only used inside Polygon). 12 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Point32 {
    pub x: f32,
    pub y: f32,
    pub z: f32,
}

/// `geometry_msgs/msg/Quaternion`: orientation, `float64` x/y/z/w. 32 bytes.
///
/// `Default` is the identity (w = 1), as in the `.msg` (`float64 w 1`) and in rclpy.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// `geometry_msgs/msg/Pose`: position and orientation. 56 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`: a pose with header. About 80–100 bytes.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// `geometry_msgs/msg/PoseArray`: poses with one header (the swarm's poses in robot-id order).
/// 4-byte count + 56 B per pose after the header (and padding to 8).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct PoseArray {
    pub header: Header,
    pub poses: Vec<Pose>,
}

/// `geometry_msgs/msg/Vector3`: a direction/rate, `float64` x/y/z. 24 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `geometry_msgs/msg/Twist`: linear and angular velocity. 48 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistStamped`: a twist with header. About 72–90 bytes.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}

/// `geometry_msgs/msg/Polygon`: `float32` vertices. 4 + 12 per point bytes.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct Polygon {
    pub points: Vec<Point32>,
}

/// `geometry_msgs/msg/PolygonStamped`: a polygon with header.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct PolygonStamped {
    pub header: Header,
    pub polygon: Polygon,
}

/// `geometry_msgs/msg/Transform`: translation and rotation of one frame relative to another (tf2's
/// unit of data). 56 bytes.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: the transform from `header.frame_id` to `child_frame_id` at
/// `header.stamp`; what `/tf` carries (inside `tf2_msgs/msg/TFMessage`), e.g. a Crazyflie's pose from
/// the Crazyswarm2 simulator.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Default)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

crate::ros_message!(Point, "geometry_msgs", "Point");
crate::ros_message!(Point32, "geometry_msgs", "Point32");
crate::ros_message!(Quaternion, "geometry_msgs", "Quaternion");
crate::ros_message!(Pose, "geometry_msgs", "Pose");
crate::ros_message!(PoseStamped, "geometry_msgs", "PoseStamped");
crate::ros_message!(PoseArray, "geometry_msgs", "PoseArray");
crate::ros_message!(Vector3, "geometry_msgs", "Vector3");
crate::ros_message!(Twist, "geometry_msgs", "Twist");
crate::ros_message!(TwistStamped, "geometry_msgs", "TwistStamped");
crate::ros_message!(Polygon, "geometry_msgs", "Polygon");
crate::ros_message!(PolygonStamped, "geometry_msgs", "PolygonStamped");
crate::ros_message!(Transform, "geometry_msgs", "Transform");
crate::ros_message!(TransformStamped, "geometry_msgs", "TransformStamped");

impl Point {
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Point { x, y, z }
    }

    /// A point in the plane (z = 0).
    pub const fn xy(x: f64, y: f64) -> Self {
        Point { x, y, z: 0.0 }
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

impl Point32 {
    pub const fn new(x: f32, y: f32, z: f32) -> Self {
        Point32 { x, y, z }
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

impl Vector3 {
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Vector3 { x, y, z }
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion::IDENTITY
    }
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Quaternion = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };

    pub const fn identity() -> Self {
        Self::IDENTITY
    }

    /// Rotation by `yaw` radians about +z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Quaternion { x: 0.0, y: 0.0, z: s, w: c }
    }

    /// Heading about +z in (-π, π] (ZYX convention: the yaw of roll-pitch-yaw). Works for
    /// non-unit quaternions too (the scale cancels).
    pub fn yaw(&self) -> f64 {
        let Quaternion { x, y, z, w } = *self;
        (2.0 * (w * z + x * y)).atan2(w * w + x * x - y * y - z * z)
    }

    pub fn norm(&self) -> f64 {
        (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt()
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite() && self.w.is_finite()
    }
}

impl Pose {
    /// A planar pose: position (x, y, 0), heading `yaw`.
    pub fn planar(x: f64, y: f64, yaw: f64) -> Self {
        Pose { position: Point::xy(x, y), orientation: Quaternion::from_yaw(yaw) }
    }

    pub fn is_finite(&self) -> bool {
        self.position.is_finite() && self.orientation.is_finite()
    }
}

impl Twist {
    /// Planar velocity command: `vx`, `vy` in m/s, `wz` in rad/s.
    pub const fn planar(vx: f64, vy: f64, wz: f64) -> Self {
        Twist { linear: Vector3::new(vx, vy, 0.0), angular: Vector3::new(0.0, 0.0, wz) }
    }

    pub fn is_finite(&self) -> bool {
        self.linear.is_finite() && self.angular.is_finite()
    }
}

impl PoseStamped {
    /// No NaN or infinity anywhere in the pose.
    pub fn is_finite(&self) -> bool {
        self.pose.is_finite()
    }
}

impl TwistStamped {
    /// No NaN or infinity anywhere in the twist.
    pub fn is_finite(&self) -> bool {
        self.twist.is_finite()
    }
}

impl Validate for Point {
    fn validate(&self) -> Result<(), ValidationError> {
        finite("x", self.x)?;
        finite("y", self.y)?;
        finite("z", self.z)
    }
}

impl Validate for Vector3 {
    fn validate(&self) -> Result<(), ValidationError> {
        finite("x", self.x)?;
        finite("y", self.y)?;
        finite("z", self.z)
    }
}

impl Validate for Quaternion {
    /// Finite and not (near) zero: a zero quaternion is no rotation at all.
    fn validate(&self) -> Result<(), ValidationError> {
        finite("x", self.x)?;
        finite("y", self.y)?;
        finite("z", self.z)?;
        finite("w", self.w)?;
        if self.norm() < 1e-6 {
            return Err(ValidationError::OutOfRange {
                field: "w".to_owned(),
                detail: "quaternion has (near) zero norm".to_owned(),
            });
        }
        Ok(())
    }
}

impl Validate for Pose {
    fn validate(&self) -> Result<(), ValidationError> {
        nested("position", self.position.validate())?;
        nested("orientation", self.orientation.validate())
    }
}

impl Validate for Twist {
    fn validate(&self) -> Result<(), ValidationError> {
        nested("linear", self.linear.validate())?;
        nested("angular", self.angular.validate())
    }
}

impl Validate for PoseStamped {
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        nested("pose", self.pose.validate())
    }
}

impl Validate for TwistStamped {
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        nested("twist", self.twist.validate())
    }
}

impl Validate for Transform {
    fn validate(&self) -> Result<(), ValidationError> {
        nested("translation", self.translation.validate())?;
        nested("rotation", self.rotation.validate())
    }
}

impl Validate for TransformStamped {
    /// Finite translation, finite non-zero rotation, valid stamp. String lengths are bounded by the
    /// container ([`crate::tf2_msgs::TFMessage`]).
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        nested("transform", self.transform.validate())
    }
}

impl Validate for PoseArray {
    fn validate(&self) -> Result<(), ValidationError> {
        nested("header", self.header.validate())?;
        for (i, p) in self.poses.iter().enumerate() {
            nested(&format!("poses[{i}]"), p.validate())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn yaw_round_trip() {
        for yaw in [0.0, 0.3, -1.2, 3.0, -3.0, PI / 2.0] {
            let q = Quaternion::from_yaw(yaw);
            assert!((q.yaw() - yaw).abs() < 1e-12, "{yaw}");
            assert!((q.norm() - 1.0).abs() < 1e-12);
        }
        // Scale does not matter.
        let q = Quaternion::from_yaw(0.7);
        let scaled = Quaternion { x: 0.0, y: 0.0, z: 3.0 * q.z, w: 3.0 * q.w };
        assert!((scaled.yaw() - 0.7).abs() < 1e-12);
        assert_eq!(Quaternion::default(), Quaternion::IDENTITY);
        assert_eq!(Quaternion::identity().yaw(), 0.0);
        assert_eq!(Pose::default().orientation.w, 1.0);
    }

    #[test]
    fn yaw_of_rolled_quaternion() {
        // 90° roll about x, then 90° yaw about z (q = q_yaw * q_roll): yaw must still read 90°.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let q_yaw = Quaternion { x: 0.0, y: 0.0, z: h, w: h };
        let q_roll = Quaternion { x: h, y: 0.0, z: 0.0, w: h };
        let q = Quaternion {
            w: q_yaw.w * q_roll.w - q_yaw.z * q_roll.z,
            x: q_yaw.w * q_roll.x,
            y: q_yaw.z * q_roll.x,
            z: q_yaw.z * q_roll.w,
        };
        assert!((q.yaw() - PI / 2.0).abs() < 1e-12, "{}", q.yaw());
    }

    #[test]
    fn finite_checks_find_nan() {
        let mut p = PoseStamped::default();
        assert!(p.is_finite());
        assert!(p.validate().is_ok());
        p.pose.orientation.z = f64::NAN;
        assert!(!p.is_finite());
        assert_eq!(p.validate().unwrap_err().field(), "pose.orientation.z");

        let mut t = TwistStamped { twist: Twist::planar(0.1, 0.0, -0.2), ..Default::default() };
        assert!(t.is_finite() && t.validate().is_ok());
        t.twist.linear.y = f64::INFINITY;
        assert!(!t.is_finite());
        assert_eq!(t.validate().unwrap_err().field(), "twist.linear.y");

        let zero = Pose { orientation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 }, ..Default::default() };
        assert!(zero.is_finite());
        assert_eq!(zero.validate().unwrap_err().field(), "orientation.w");
    }

    #[test]
    fn planar_helpers() {
        let p = Pose::planar(1.0, -2.0, 0.5);
        assert_eq!(p.position, Point::new(1.0, -2.0, 0.0));
        assert!((p.orientation.yaw() - 0.5).abs() < 1e-12);
        let t = Twist::planar(0.2, -0.1, 0.3);
        assert_eq!((t.linear.x, t.linear.y, t.angular.z), (0.2, -0.1, 0.3));
        assert_eq!((t.linear.z, t.angular.x, t.angular.y), (0.0, 0.0, 0.0));
    }
}
