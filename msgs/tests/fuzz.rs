//! Fuzz of every message decoder: CDR bytes from the network, arbitrary or a valid encoding with
//! bytes changed, decode (as a ros2-client Subscription does) to a value or an error and never
//! panic; a decoded value's `validate()` never panics either (tests/decode_alloc.rs: a declared
//! length far beyond the payload allocates nothing in proportion to it).
//!
//! Cases per message type: `FUZZ_CASES` (256 by default; docs/limits.md gives a longer run).

mod common;

use common::encode_payload;
use coverage_msgs::builtin_interfaces::{Duration, Time};
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use coverage_msgs::geometry_msgs::*;
use coverage_msgs::nav_msgs::{MapMetaData, OccupancyGrid};
use coverage_msgs::rosgraph_msgs::Clock;
use coverage_msgs::sensor_msgs::{BatteryState, CompressedImage};
use coverage_msgs::std_msgs::{ColorRGBA, Header};
use coverage_msgs::visualization_msgs::{Marker, MarkerArray, MeshFile, UVCoordinate};
use coverage_msgs::Validate;
use proptest::prelude::*;
use ros2_client::dds::rustdds::{
    bytes::Bytes, no_key::DeserializerAdapter, CDRDeserializerAdapter, RepresentationIdentifier, SerializedPayload,
};
use serde::{de::DeserializeOwned, Serialize};

fn cases() -> u32 {
    std::env::var("FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(256)
}

/// Decodes a payload in both byte orders, as a Subscription does; Ok or Err, never a panic.
fn decode<T: DeserializeOwned>(payload: &[u8]) -> Vec<Result<T, String>> {
    [RepresentationIdentifier::CDR_LE, RepresentationIdentifier::CDR_BE]
        .into_iter()
        .map(|rep| CDRDeserializerAdapter::<T>::from_bytes(payload, rep).map_err(|e| format!("{e:?}")))
        .collect()
}

/// Decodes, and validates what decoded (for the types received from the network).
fn decode_validated<T: DeserializeOwned + Validate>(payload: &[u8]) {
    for v in decode::<T>(payload).into_iter().flatten() {
        let _ = v.validate();
    }
}

/// A valid encoding of `v` with `edits` (offset, byte) applied and cut to `keep` bytes.
fn mutated<T: Serialize>(v: &T, edits: &[(usize, u8)], keep: usize) -> Vec<u8> {
    let mut b = encode_payload(v);
    if !b.is_empty() {
        for &(at, byte) in edits {
            let i = at % b.len();
            b[i] = byte;
        }
    }
    b.truncate(keep.max(1));
    b
}

fn marker() -> Marker {
    Marker {
        header: Header::new(Time::new(1, 2), "world"),
        ns: "hull".into(),
        points: vec![Point::xy(0.0, 0.0), Point::xy(1.0, 0.0)],
        colors: vec![ColorRGBA::new(0.0, 1.0, 0.0, 0.5)],
        uv_coordinates: vec![UVCoordinate { u: 1.0, v: 0.0 }],
        text: "t".into(),
        mesh_file: MeshFile { filename: "m".into(), data: vec![9] },
        ..Marker::default()
    }
}

/// Applies `$check` to arbitrary bytes and to mutated valid encodings of one type.
macro_rules! fuzz_types {
    ($($test:ident: $ty:ty = $seed:expr, $check:ident;)*) => {$(
        proptest! {
            #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]
            #[test]
            fn $test(
                bytes in proptest::collection::vec(any::<u8>(), 0..512),
                edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..6),
                keep in 0usize..4096,
            ) {
                $check::<$ty>(&bytes);
                let seed: $ty = $seed;
                $check::<$ty>(&mutated(&seed, &edits, keep));
            }
        }
    )*};
}

fn decode_only<T: DeserializeOwned>(payload: &[u8]) {
    let _ = decode::<T>(payload);
}

fuzz_types! {
    fuzz_time: Time = Time::new(5, 6), decode_validated;
    fuzz_duration: Duration = Duration::new(5, 6), decode_validated;
    fuzz_clock: Clock = Clock::default(), decode_only;
    fuzz_header: Header = Header::new(Time::new(1, 2), "world"), decode_validated;
    fuzz_point: Point = Point::xy(1.0, 2.0), decode_validated;
    fuzz_point32: Point32 = Point32::new(1.0, 2.0, 3.0), decode_only;
    fuzz_vector3: Vector3 = Vector3::new(1.0, 2.0, 3.0), decode_validated;
    fuzz_quaternion: Quaternion = Quaternion::from_yaw(0.5), decode_validated;
    fuzz_pose: Pose = Pose::planar(1.0, 2.0, 0.5), decode_validated;
    fuzz_pose_stamped: PoseStamped = PoseStamped::default(), decode_validated;
    fuzz_pose_array: PoseArray = PoseArray { poses: vec![Pose::default(); 3], ..PoseArray::default() }, decode_validated;
    fuzz_twist: Twist = Twist::planar(0.1, 0.2, 0.3), decode_validated;
    fuzz_twist_stamped: TwistStamped = TwistStamped::default(), decode_validated;
    fuzz_polygon: Polygon = Polygon { points: vec![Point32::default(); 2] }, decode_only;
    fuzz_polygon_stamped: PolygonStamped = PolygonStamped::default(), decode_only;
    fuzz_region_assignment: RegionAssignment = RegionAssignment {
        hull: vec![Point::xy(0.0, 0.0); 3],
        robot_ids: vec![1, 2],
        robot_radii_m: vec![1.0, 2.0],
        robot_bases: vec![Point::default(); 2],
        grid_centres: vec![Point::default(); 2],
        ..RegionAssignment::default()
    }, decode_validated;
    fuzz_density_patch: DensityPatch = DensityPatch {
        width: 2, height: 2, values: vec![0.5; 4], robot_positions: vec![Point::default()], ..DensityPatch::default()
    }, decode_validated;
    fuzz_region_status: RegionStatus = RegionStatus::default(), decode_validated;
    fuzz_controller_status: ControllerStatus = ControllerStatus::default(), decode_validated;
    fuzz_key_value: KeyValue = KeyValue::new("a", "b"), decode_only;
    fuzz_diagnostic_status: DiagnosticStatus = DiagnosticStatus {
        values: vec![KeyValue::new("k", "v")], ..DiagnosticStatus::default()
    }, decode_validated;
    fuzz_diagnostic_array: DiagnosticArray = DiagnosticArray {
        status: vec![DiagnosticStatus::default()], ..DiagnosticArray::default()
    }, decode_validated;
    fuzz_map_meta_data: MapMetaData = MapMetaData::default(), decode_only;
    fuzz_occupancy_grid: OccupancyGrid = OccupancyGrid { data: vec![1, 2, 3], ..OccupancyGrid::default() }, decode_only;
    fuzz_compressed_image: CompressedImage = CompressedImage::default(), decode_only;
    fuzz_battery_state: BatteryState = BatteryState { cell_voltage: vec![4.0], ..BatteryState::default() }, decode_validated;
    fuzz_color: ColorRGBA = ColorRGBA::default(), decode_only;
    fuzz_uv: UVCoordinate = UVCoordinate::default(), decode_only;
    fuzz_mesh_file: MeshFile = MeshFile::default(), decode_only;
    fuzz_marker: Marker = marker(), decode_only;
    fuzz_marker_array: MarkerArray = MarkerArray { markers: vec![marker(), Marker::default()] }, decode_only;
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]
    /// The RTPS payload header (representation identifier) from arbitrary bytes: Ok or Err.
    #[test]
    fn fuzz_payload_header(bytes in proptest::collection::vec(any::<u8>(), 0..64)) {
        let _ = SerializedPayload::from_bytes(&Bytes::copy_from_slice(&bytes));
    }
}
