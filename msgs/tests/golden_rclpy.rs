//! Golden CDR bytes produced by rclpy (rmw_fastrtps_cpp / Fast CDR), not by this crate:
//! `tests/interop/make_golden.py` wrote `golden/<package>__<Type>[__variant].{hex,json}`.
//!
//! For each file: decode rclpy's bytes with the Rust struct and compare with the values rclpy used
//! (from the JSON, plus a few literal spot checks), and encode those values with ros2-client's
//! serializer and compare with rclpy's bytes byte for byte, *including* the 4-byte encapsulation
//! header: rclpy's bytes start with `00 01 00 00`; ros2-client's `CDRSerializerAdapter::to_bytes`
//! emits the bare payload and RustDDS's `SerializedPayload` adds the header (see `common`).
//!
//! Fast CDR leaves alignment padding uninitialised; the golden files were made so that padding
//! reads 00 (RustDDS writes zeros), and the JSON lists the padding offsets that were observed. The
//! tests also overwrite those bytes with garbage and check the Rust decoder still reads the same
//! values, as it must with real rclpy traffic.

mod common;

use common::{decode_wire, encode_payload, encode_wire, from_hex, CDR_LE_HEADER};
use coverage_msgs::builtin_interfaces::{Duration, Time};
use coverage_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use coverage_msgs::geometry_msgs::*;
use coverage_msgs::nav_msgs::{MapMetaData, OccupancyGrid};
use coverage_msgs::rosgraph_msgs::Clock;
use coverage_msgs::sensor_msgs::{BatteryState, CompressedImage};
use coverage_msgs::std_msgs::{ColorRGBA, Header};
use coverage_msgs::std_srvs::{Empty, EmptyRequest, EmptyResponse, SetBool, Trigger, TriggerResponse};
use coverage_msgs::visualization_msgs::{Marker, MarkerArray, MeshFile, UVCoordinate};
use coverage_msgs::{RosMessage, RosService, Validate};
use ros2_client::dds::rustdds::{no_key::DeserializerAdapter, CDRDeserializerAdapter, RepresentationIdentifier};
use serde::{de::DeserializeOwned, Serialize};
use std::collections::BTreeSet;
use std::fmt::Debug;
use std::path::PathBuf;

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

struct Golden {
    bytes: Vec<u8>,
    padding: Vec<usize>,
}

/// Runs every check on one golden file and returns the decoded value for spot checks.
fn golden<T>(stem: &str) -> (T, Golden)
where
    T: Serialize + DeserializeOwned + PartialEq + Debug + RosMessage,
{
    assert!(stem.starts_with(&format!("{}__{}", T::PACKAGE, T::NAME)), "{stem}");
    golden_as::<T>(stem, T::TYPE_NAME)
}

/// [`golden`] for a service's request or response, `S::REQUEST_TYPE_NAME` / `RESPONSE_TYPE_NAME`.
fn golden_request<S: RosService>(stem: &str) -> (S::Request, Golden)
where
    S::Request: PartialEq + Debug,
{
    assert!(stem.starts_with(&format!("{}__{}_Request", S::PACKAGE, S::NAME)), "{stem}");
    golden_as::<S::Request>(stem, S::REQUEST_TYPE_NAME)
}

fn golden_response<S: RosService>(stem: &str) -> (S::Response, Golden)
where
    S::Response: PartialEq + Debug,
{
    assert!(stem.starts_with(&format!("{}__{}_Response", S::PACKAGE, S::NAME)), "{stem}");
    golden_as::<S::Response>(stem, S::RESPONSE_TYPE_NAME)
}

/// Decodes a payload the way a ros2-client subscription does, trailing bytes allowed.
fn decode_payload<T: DeserializeOwned>(payload: &[u8]) -> T {
    CDRDeserializerAdapter::<T>::from_bytes(payload, RepresentationIdentifier::CDR_LE).expect("CDR deserialization")
}

fn golden_as<T>(stem: &str, type_name: &str) -> (T, Golden)
where
    T: Serialize + DeserializeOwned + PartialEq + Debug,
{
    let dir = golden_dir();
    let hex = std::fs::read_to_string(dir.join(format!("{stem}.hex"))).expect("hex file");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{stem}.json"))).expect("json file"))
            .expect("json");
    let bytes = from_hex(&hex);
    assert_eq!(meta["type"], type_name, "{stem}: golden type vs the Rust type's name");
    assert_eq!(bytes[..4], CDR_LE_HEADER, "{stem}: encapsulation header");

    let expected: T = serde_json::from_value(meta["values"].clone()).expect("values json -> struct");
    let encoded = encode_wire(&expected);
    // Fast CDR pads a payload shorter than 4 bytes (e.g. rosidl's one-byte placeholder struct) to 4;
    // RustDDS sends the bare bytes. Both decoders read either form.
    let len = if encoded.len() < 8 && bytes.len() == 8 { encoded.len() } else { bytes.len() };
    let decoded: T = decode_wire(&bytes[..len]);
    assert_eq!(decoded, expected, "{stem}: decoding rclpy's bytes");
    assert_eq!(decode_payload::<T>(&bytes[4..]), expected, "{stem}: decoding rclpy's padded payload");

    assert_eq!(hexs(&encoded), hexs(&bytes[..len]), "{stem}: encoding differs from rclpy");
    assert_eq!(encode_payload(&expected)[..], bytes[4..len], "{stem}: bare payload");

    let padding: Vec<usize> =
        meta["padding"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
    let mut dirty = bytes.clone();
    for &i in &padding {
        assert!(i >= 4 && i < bytes.len(), "{stem}: padding offset {i}");
        if i < len {
            assert_eq!(encoded[i], 0, "{stem}: RustDDS padding at {i} not zero");
        }
        dirty[i] = 0xA5;
    }
    let from_dirty: T = decode_wire(&dirty[..len]);
    assert_eq!(from_dirty, expected, "{stem}: decoding with garbage in the padding");
    assert_eq!(decode_payload::<T>(&dirty[4..]), expected, "{stem}: decoding the padded payload with garbage");
    (decoded, Golden { bytes, padding })
}

fn hexs(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect::<Vec<_>>().join(" ")
}

/// Padding offsets as offsets into the CDR payload (after the 4-byte header).
fn payload_padding(g: &Golden) -> Vec<usize> {
    g.padding.iter().map(|i| i - 4).collect()
}

const TESTED: &[&str] = &[
    "builtin_interfaces__Time",
    "builtin_interfaces__Duration",
    "std_msgs__Header",
    "std_msgs__Header__empty_frame",
    "std_msgs__ColorRGBA",
    "geometry_msgs__Point",
    "geometry_msgs__Point32",
    "geometry_msgs__Quaternion",
    "geometry_msgs__Pose",
    "geometry_msgs__PoseStamped",
    "geometry_msgs__PoseArray",
    "geometry_msgs__PoseArray__empty",
    "geometry_msgs__Vector3",
    "geometry_msgs__Twist",
    "geometry_msgs__TwistStamped",
    "geometry_msgs__Polygon",
    "geometry_msgs__Polygon__empty",
    "geometry_msgs__PolygonStamped",
    "rosgraph_msgs__Clock",
    "nav_msgs__MapMetaData",
    "nav_msgs__OccupancyGrid",
    "sensor_msgs__CompressedImage",
    "sensor_msgs__BatteryState",
    "visualization_msgs__UVCoordinate",
    "visualization_msgs__MeshFile",
    "visualization_msgs__Marker",
    "visualization_msgs__Marker__text",
    "visualization_msgs__MarkerArray",
    "visualization_msgs__MarkerArray__empty",
    "diagnostic_msgs__KeyValue",
    "diagnostic_msgs__DiagnosticStatus",
    "diagnostic_msgs__DiagnosticArray",
    "diagnostic_msgs__DiagnosticArray__empty",
    "geometry_msgs__Transform",
    "geometry_msgs__TransformStamped",
    "std_srvs__Empty_Request",
    "std_srvs__Empty_Response",
    "std_srvs__Trigger_Request",
    "std_srvs__Trigger_Response",
    "std_srvs__SetBool_Request",
    "std_srvs__SetBool_Response",
];

#[test]
fn every_golden_file_is_tested() {
    let on_disk: BTreeSet<String> = std::fs::read_dir(golden_dir())
        .unwrap()
        .filter_map(|e| e.unwrap().file_name().into_string().ok())
        .filter_map(|n| n.strip_suffix(".hex").map(str::to_owned))
        .collect();
    let tested: BTreeSet<String> = TESTED.iter().map(|s| s.to_string()).collect();
    assert_eq!(on_disk, tested);
}

#[test]
fn builtin_interfaces() {
    let (t, g) = golden::<Time>("builtin_interfaces__Time");
    assert_eq!(t, Time::new(-123456, 999_999_999));
    assert_eq!(g.bytes.len(), 4 + 8);
    let (d, _) = golden::<Duration>("builtin_interfaces__Duration");
    assert_eq!(d, Duration::new(-2, 500_000_000));
    assert_eq!(d.to_secs_f64(), -1.5);
    let (c, _) = golden::<Clock>("rosgraph_msgs__Clock");
    assert_eq!(c.clock, Time::new(1_700_000_000, 42));
}

#[test]
fn std_msgs() {
    let (h, g) = golden::<Header>("std_msgs__Header");
    assert_eq!(h, Header::new(Time::new(-7, 123), "map_5"));
    // 8 stamp + 4 length + 5 chars + NUL; no trailing padding.
    assert_eq!(g.bytes.len(), 4 + 8 + 4 + 6);
    let (h, g) = golden::<Header>("std_msgs__Header__empty_frame");
    assert_eq!(h.frame_id, "");
    // An empty string is still length 1 + NUL.
    assert_eq!(g.bytes[4 + 8..], [1, 0, 0, 0, 0]);
    let (c, _) = golden::<ColorRGBA>("std_msgs__ColorRGBA");
    assert_eq!(c, ColorRGBA::new(0.25, -0.5, 1.0, 0.75));
}

#[test]
fn geometry_msgs_plain() {
    let (p, _) = golden::<Point>("geometry_msgs__Point");
    assert_eq!(p, Point::new(-1.5, 2250.0, -0.001));
    let (p, _) = golden::<Point32>("geometry_msgs__Point32");
    assert_eq!(p, Point32::new(0.5, -1.25, 3.0));
    let (q, _) = golden::<Quaternion>("geometry_msgs__Quaternion");
    assert_eq!(q, Quaternion { x: 0.125, y: -0.25, z: 0.5, w: 0.8125 });
    let (p, _) = golden::<Pose>("geometry_msgs__Pose");
    assert_eq!(p.orientation, Quaternion { x: 0.0, y: 0.0, z: -0.6, w: 0.8 });
    let (v, _) = golden::<Vector3>("geometry_msgs__Vector3");
    assert_eq!(v, Vector3::new(-0.1, 0.2, -3.0));
    let (t, _) = golden::<Twist>("geometry_msgs__Twist");
    assert_eq!(t.angular.z, -1.75);
    let (poly, _) = golden::<Polygon>("geometry_msgs__Polygon");
    assert_eq!(poly.points.len(), 3);
    assert_eq!(poly.points[2], Point32::new(1.0, 1.75, -4.0));
    let (poly, g) = golden::<Polygon>("geometry_msgs__Polygon__empty");
    assert!(poly.points.is_empty());
    assert_eq!(g.bytes[4..], [0, 0, 0, 0]);
}

#[test]
fn stamped_alignment() {
    // Header with a 5-character frame_id ends at payload offset 18; Pose's float64s start at 24.
    let (p, g) = golden::<PoseStamped>("geometry_msgs__PoseStamped");
    assert_eq!(p.header, Header::new(Time::new(1_700_000_000, 5), "abcde"));
    assert_eq!(p.pose.position, Point::new(-3.25, 4.5, 0.0));
    assert!((p.pose.orientation.yaw() - 2.0 * 0.6f64.atan2(0.8)).abs() < 1e-12);
    assert!(p.is_finite());
    assert_eq!(payload_padding(&g), (18..24).collect::<Vec<_>>());
    assert_eq!(g.bytes.len(), 4 + 24 + 56);
    assert_eq!(g.bytes[4 + 24..4 + 32], (-3.25f64).to_le_bytes());

    // 12-character frame_id: header ends at 25, 7 padding bytes.
    let (t, g) = golden::<TwistStamped>("geometry_msgs__TwistStamped");
    assert_eq!(t.header.frame_id, "robot_3/base");
    assert_eq!(t.twist, Twist::planar(1.5, 0.0, 0.25));
    assert_eq!(payload_padding(&g), (25..32).collect::<Vec<_>>());

    // 2-character frame_id: header ends at 15, 1 padding byte before the u32 sequence length;
    // Point32 needs only 4-byte alignment.
    let (ps, g) = golden::<PolygonStamped>("geometry_msgs__PolygonStamped");
    assert_eq!(ps.header, Header::new(Time::new(-1, 1), "r2"));
    assert_eq!(ps.polygon.points[1], Point32::new(16.0, -0.375, 0.0));
    assert_eq!(payload_padding(&g), vec![15]);
}

#[test]
fn nav_msgs() {
    let (m, g) = golden::<MapMetaData>("nav_msgs__MapMetaData");
    assert_eq!((m.resolution, m.width, m.height), (0.125, 7, 3));
    assert_eq!(m.map_load_time, Time::new(99, 1000));
    assert_eq!(m.origin.position, Point::new(-10.0, -5.5, 0.0));
    // Time(8) + f32 + u32 + u32 = 20, padded to 24 for the Pose.
    assert_eq!(payload_padding(&g), vec![20, 21, 22, 23]);
    assert_eq!(g.bytes.len(), 4 + 24 + 56);

    let (o, _) = golden::<OccupancyGrid>("nav_msgs__OccupancyGrid");
    assert_eq!(o.header.frame_id, "map");
    assert_eq!(o.info, m);
    assert_eq!(o.data.len(), 21);
    assert_eq!(&o.data[..4], &[-1, 0, 100, 50]);
    assert_eq!(&o.data[14..16], &[-128, 127]);
}

#[test]
fn battery_state() {
    let (b, _) = golden::<BatteryState>("sensor_msgs__BatteryState");
    assert_eq!((b.voltage, b.charge, b.percentage), (12.5, 0.25, 0.5));
    assert_eq!(b.power_supply_status, BatteryState::POWER_SUPPLY_STATUS_DISCHARGING);
    assert_eq!(b.power_supply_technology, BatteryState::POWER_SUPPLY_TECHNOLOGY_LIPO);
    assert!(b.present);
    assert_eq!(b.cell_voltage, [4.25, 4.125, 4.0]);
    assert_eq!((b.location.as_str(), b.serial_number.as_str()), ("base_1", "sim"));
    b.validate().unwrap();
}

#[test]
fn marker_parts() {
    let (c, _) = golden::<CompressedImage>("sensor_msgs__CompressedImage");
    assert_eq!((c.format.as_str(), c.data.as_slice()), ("png", &[1u8, 2, 3][..]));
    let (uv, _) = golden::<UVCoordinate>("visualization_msgs__UVCoordinate");
    assert_eq!(uv, UVCoordinate { u: 0.5, v: -0.25 });
    let (mf, _) = golden::<MeshFile>("visualization_msgs__MeshFile");
    assert_eq!(mf, MeshFile { filename: "m.dae".into(), data: vec![9, 8, 7, 6, 5] });
}

#[test]
fn markers() {
    let (m, _) = golden::<Marker>("visualization_msgs__Marker");
    assert_eq!(m.header.frame_id, "world");
    assert_eq!((m.ns.as_str(), m.id, m.marker_type, m.action), ("cov", -4, Marker::LINE_STRIP, Marker::ADD));
    assert_eq!(m.lifetime, Duration::new(1, 500_000_000));
    assert!(m.frame_locked && m.mesh_use_embedded_materials);
    assert_eq!(m.points, vec![Point::new(0.0, 0.0, 0.0), Point::new(1.5, -2.5, 0.25)]);
    assert_eq!(m.colors, vec![ColorRGBA::new(0.0, 1.0, 0.0, 1.0)]);
    assert_eq!(m.texture_resource, "tex://a");
    assert_eq!((m.texture.header.frame_id.as_str(), m.texture.format.as_str()), ("c", "jpeg"));
    assert_eq!(m.texture.data, vec![255, 0, 7]);
    assert_eq!(m.uv_coordinates, vec![UVCoordinate { u: 0.25, v: 0.75 }]);
    assert_eq!((m.text.as_str(), m.mesh_resource.as_str()), ("hello", ""));
    assert_eq!(m.mesh_file, MeshFile { filename: "m.stl".into(), data: vec![1] });

    let (t, _) = golden::<Marker>("visualization_msgs__Marker__text");
    assert_eq!((t.marker_type, t.text.as_str()), (Marker::TEXT_VIEW_FACING, "coverage 0.93"));
    assert!(!t.frame_locked && t.points.is_empty());

    let (a, g) = golden::<MarkerArray>("visualization_msgs__MarkerArray");
    assert_eq!(a.markers.len(), 3);
    assert_eq!(a.markers[0], Marker::delete_all(Header::default(), ""));
    assert_eq!(a.markers[1], m);
    assert_eq!(a.markers[2], t);
    assert!(!g.padding.is_empty());

    let (e, g) = golden::<MarkerArray>("visualization_msgs__MarkerArray__empty");
    assert!(e.markers.is_empty());
    assert_eq!(g.bytes.len(), 8);
}

#[test]
fn pose_array() {
    // 'world' header ends at payload offset 18: 2 padding bytes before the u32 count, float64s from 24.
    let (a, g) = golden::<PoseArray>("geometry_msgs__PoseArray");
    assert_eq!(a.header, Header::new(Time::new(2, 20_000_000), "world"));
    assert_eq!(a.poses.len(), 2);
    assert_eq!(a.poses[1].position, Point::new(-7.0, 19.125, 0.5));
    assert_eq!(payload_padding(&g), vec![18, 19]);
    assert_eq!(g.bytes[4 + 20..4 + 24], 2u32.to_le_bytes());
    assert_eq!(g.bytes.len(), 4 + 24 + 2 * 56);
    assert!(a.validate().is_ok());
    let (e, g) = golden::<PoseArray>("geometry_msgs__PoseArray__empty");
    assert!(e.poses.is_empty());
    assert_eq!(g.bytes.len(), 4 + 20);
}

#[test]
fn diagnostic_msgs() {
    let (kv, _) = golden::<KeyValue>("diagnostic_msgs__KeyValue");
    assert_eq!(kv, KeyValue::new("zeta", "0.4375"));
    let (s, _) = golden::<DiagnosticStatus>("diagnostic_msgs__DiagnosticStatus");
    assert_eq!(s.level, DiagnosticStatus::WARN);
    assert_eq!(s.values[1], KeyValue::new("qp_fallbacks", 2));
    s.validate().unwrap();
    let (a, _) = golden::<DiagnosticArray>("diagnostic_msgs__DiagnosticArray");
    assert_eq!(a.status.len(), 2);
    assert_eq!(a.status[0].level, DiagnosticStatus::OK);
    assert_eq!(a.status[1], s);
    assert_eq!(a.header.frame_id, "world");
    let (e, _) = golden::<DiagnosticArray>("diagnostic_msgs__DiagnosticArray__empty");
    assert!(e.status.is_empty());
    let mut bad = s.clone();
    bad.level = 7;
    assert_eq!(bad.validate().unwrap_err().field(), "level");
}

#[test]
fn transforms() {
    let (t, g) = golden::<Transform>("geometry_msgs__Transform");
    assert_eq!(t.translation, Vector3::new(1.5, -0.25, 3.0));
    assert_eq!(t.rotation, Quaternion { x: 0.0, y: 0.0, z: 0.6, w: 0.8 });
    assert_eq!(g.bytes.len(), 4 + 56);
    t.validate().unwrap();
    // 'world' header ends at 18: the child_frame_id length at 20; "cf231" and NUL end at 30, the
    // float64s start at 32.
    let (ts, g) = golden::<TransformStamped>("geometry_msgs__TransformStamped");
    assert_eq!(ts.header, Header::new(Time::new(7, 8), "world"));
    assert_eq!(ts.child_frame_id, "cf231");
    assert_eq!(ts.transform, t);
    assert_eq!(g.bytes[4 + 20..4 + 24], 6u32.to_le_bytes());
    assert_eq!(g.bytes.len(), 4 + 32 + 56);
    ts.validate().unwrap();
}

#[test]
fn std_srvs() {
    // rosidl's placeholder member: one zero byte, which Fast CDR pads to a 4-byte payload.
    let (e, g) = golden_request::<Empty>("std_srvs__Empty_Request");
    assert_eq!(e, EmptyRequest::default());
    assert_eq!(g.bytes[4..], [0, 0, 0, 0]);
    assert_eq!(encode_payload(&e), [0]);
    let (e, _) = golden_response::<Empty>("std_srvs__Empty_Response");
    assert_eq!(e, EmptyResponse::default());
    let (t, _) = golden_request::<Trigger>("std_srvs__Trigger_Request");
    assert_eq!(t.structure_needs_at_least_one_member, 0);
    let (t, g) = golden_response::<Trigger>("std_srvs__Trigger_Response");
    assert_eq!(t, TriggerResponse::new(true, "armed"));
    // bool, 3 padding bytes, the string's length at 4.
    assert_eq!(g.bytes[4 + 4..4 + 8], 6u32.to_le_bytes());
    t.validate().unwrap();
    let (b, _) = golden_request::<SetBool>("std_srvs__SetBool_Request");
    assert!(b.data);
    let (b, _) = golden_response::<SetBool>("std_srvs__SetBool_Response");
    assert_eq!((b.success, b.message.as_str()), (false, "motors locked"));
    b.validate().unwrap();
}
