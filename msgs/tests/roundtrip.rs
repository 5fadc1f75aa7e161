//! Serialize -> deserialize through the CDR serializer ros2-client uses equals the original.

mod common;

use common::{encode_payload, encode_wire, round_trip, CDR_LE_HEADER};
use coverage_msgs::builtin_interfaces::{Duration, Time};
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::crazyflie_interfaces::*;
use coverage_msgs::geometry_msgs::*;
use coverage_msgs::nav_msgs::{MapMetaData, OccupancyGrid};
use coverage_msgs::rosgraph_msgs::Clock;
use coverage_msgs::sensor_msgs::CompressedImage;
use coverage_msgs::std_msgs::{ColorRGBA, Header};
use coverage_msgs::std_srvs::*;
use coverage_msgs::tf2_msgs::TFMessage;
use coverage_msgs::visualization_msgs::{Marker, MarkerArray, MeshFile, UVCoordinate};
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;

fn check<T: Serialize + DeserializeOwned + PartialEq + Debug>(v: T) {
    let back = round_trip(&v);
    assert_eq!(back, v);
    // ros2-client's serializer emits the bare payload; the writer adds the header.
    let wire = encode_wire(&v);
    assert_eq!(wire[..4], CDR_LE_HEADER);
    assert_eq!(wire[4..], encode_payload(&v)[..]);
}

fn header(frame: &str) -> Header {
    Header::new(Time::new(-42, 999_999_999), frame)
}

#[test]
fn builtin_and_std() {
    check(Time::new(i32::MIN, 0));
    check(Time::new(i32::MAX, 999_999_999));
    check(Duration::new(-5, 1));
    check(header(""));
    check(header("odd"));
    check(header("frame_with_17_chr"));
    check(ColorRGBA::new(0.1, -0.2, 1e-30, f32::MAX));
    check(Clock { clock: Time::new(1_700_000_000, 7) });
}

#[test]
fn geometry() {
    check(Point::new(-1e300, 5e-324, 0.1));
    check(Point32::new(-0.3, 7.0, f32::MIN_POSITIVE));
    check(Quaternion::from_yaw(-2.5));
    check(Pose::planar(3.3, -4.4, 1.1));
    check(PoseStamped { header: header("abcde"), pose: Pose::planar(-3.25, 4.5, 0.3) });
    check(Vector3::new(1.0, -2.0, 3.0));
    check(Twist::planar(0.5, -0.25, 1.5));
    check(TwistStamped { header: header("r"), twist: Twist::planar(0.1, 0.2, 0.3) });
    check(Polygon::default());
    check(Polygon { points: vec![Point32::new(1.0, 2.0, 3.0); 5] });
    check(PolygonStamped {
        header: header("xy"),
        polygon: Polygon { points: vec![Point32::new(-1.5, 2.5, 0.0), Point32::new(0.0, 1.0, 0.0)] },
    });
}

#[test]
fn nav_and_visualization() {
    let info = MapMetaData {
        map_load_time: Time::new(1, 2),
        resolution: 0.1,
        width: 3,
        height: 2,
        origin: Pose::planar(-10.0, -10.0, 0.0),
    };
    check(info);
    check(OccupancyGrid { header: header("map"), info, data: vec![-1, 0, 100, 50, 3, -128] });
    check(OccupancyGrid::default());
    check(UVCoordinate { u: 0.5, v: 0.25 });
    check(MeshFile { filename: "x.stl".into(), data: vec![0, 255, 7] });
    check(CompressedImage { header: header("cam"), format: "png".into(), data: vec![1, 2, 3, 4, 5] });
    let marker = Marker {
        header: header("world"),
        ns: "hull".into(),
        id: 3,
        marker_type: Marker::LINE_STRIP,
        action: Marker::ADD,
        pose: Pose::default(),
        scale: Vector3::new(0.05, 0.0, 0.0),
        color: ColorRGBA::new(1.0, 0.0, 0.0, 1.0),
        lifetime: Duration::new(2, 0),
        frame_locked: true,
        points: vec![Point::xy(0.0, 0.0), Point::xy(1.0, 0.0), Point::xy(0.0, 1.0)],
        colors: vec![ColorRGBA::new(0.0, 1.0, 0.0, 0.5)],
        texture_resource: "t".into(),
        texture: CompressedImage::default(),
        uv_coordinates: vec![UVCoordinate { u: 1.0, v: 0.0 }],
        text: "region 3".into(),
        mesh_resource: "package://m.dae".into(),
        mesh_file: MeshFile { filename: "m".into(), data: vec![9] },
        mesh_use_embedded_materials: true,
    };
    check(marker.clone());
    check(Marker::default());
    check(MarkerArray { markers: vec![Marker::delete_all(header(""), ""), marker] });
    check(MarkerArray::default());
}

fn sample_assignment() -> RegionAssignment {
    RegionAssignment {
        header: header("world"),
        region_index: 1,
        region_count: 4,
        hull: vec![Point::xy(0.0, 0.0), Point::xy(4.0, 0.0), Point::xy(4.0, 3.0), Point::xy(0.0, 3.0)],
        centroid: Point::xy(2.0, 1.5),
        area_m2: 12.0,
        robot_ids: vec![0, 5, 9],
        robot_radii_m: vec![2.1, 2.39, 1.75],
        robot_bases: vec![Point::xy(0.5, 0.5), Point::xy(3.5, 0.5), Point::xy(2.0, 2.5)],
        grid_centres: (0..12).map(|i| Point::xy(0.5 + (i % 4) as f64, 0.5 + (i / 4) as f64)).collect(),
        grid_size_m: 1.0,
        maco_efficiency: 0.8731,
        optimum_efficiency: 0.9012,
        grid_indices: (3..15).collect(),
        ..common::plan_fields()
    }
}

#[test]
fn own_messages() {
    check(sample_assignment());
    check(RegionAssignment::default());
    check(DensityPatch {
        header: header("world"),
        step: u64::MAX,
        robot_id: 7,
        region_index: 2,
        origin_x: -10.05,
        origin_y: 3.3,
        resolution_m: 0.1,
        raster_nx: 200,
        raster_ny: 150,
        ix0: -2,
        iy0: 17,
        width: 3,
        height: 2,
        values: vec![0.0, 1.0, 0.123456789012345, -1e-12, 5.5, 1.0 / 3.0],
        robot_positions: vec![Point::xy(1.0 / 3.0, -7.25), Point { x: 1e-300, y: 0.0, z: -0.0 }],
    });
    check(RegionStatus {
        header: header("world"),
        step: 12345,
        region_index: 3,
        coverage_ratio: 0.6180339887,
        density_integral: 123.456,
        model_integral: 150.0,
    });
    check(ControllerStatus {
        header: header("robot_4"),
        robot_id: 4,
        step: 99,
        inside_region: true,
        mass: 3.25,
        qp_solves: 1_000_000,
        qp_fallbacks: 3,
        stale_events: 1,
        input_age_s: 0.05,
        qp_clamped: 999_000,
        qp_solved: 997,
        qp_almost_solved: 2,
        qp_binding_rows_total: 1_500,
        qp_max_iterations: 11,
    });
}

#[test]
fn nan_optimum_survives_the_wire() {
    let mut a = sample_assignment();
    a.optimum_efficiency = f64::NAN;
    let back = round_trip(&a);
    assert!(back.optimum_efficiency.is_nan());
    assert_eq!(back.optimum_efficiency.to_bits(), f64::NAN.to_bits());
    a.optimum_efficiency = 0.0;
    let mut back = back;
    back.optimum_efficiency = 0.0;
    assert_eq!(back, a);
}

fn transform(frame: &str, child: &str, x: f64) -> TransformStamped {
    TransformStamped {
        header: header(frame),
        child_frame_id: child.into(),
        transform: Transform { translation: Vector3::new(x, -0.5, 0.75), rotation: Quaternion::from_yaw(0.4) },
    }
}

#[test]
fn transforms() {
    check(Transform { translation: Vector3::new(1.0, 2.0, 3.0), rotation: Quaternion::from_yaw(-1.0) });
    check(Transform::default());
    check(transform("world", "cf231", 1.25));
    check(transform("", "", 0.0));
    check(TFMessage::default());
    check(TFMessage { transforms: (0..7).map(|i| transform("world", &format!("cf{i}"), i as f64)).collect() });
}

#[test]
fn crazyflie_interfaces() {
    check(FullState {
        header: header("world"),
        pose: Pose::planar(1.5, -2.0, 0.3),
        twist: Twist::planar(0.1, -0.2, 0.05),
        acc: Vector3::new(0.0, 0.5, -9.81),
    });
    check(FullState::default());
    check(Status {
        header: header("cf7"),
        supervisor_info: Status::SUPERVISOR_INFO_CAN_BE_ARMED | Status::SUPERVISOR_INFO_IS_LOCKED,
        battery_voltage: 4.125,
        pm_state: Status::PM_STATE_LOW_POWER,
        rssi: 255,
        num_rx_broadcast: u32::MAX,
        num_tx_broadcast: 1,
        num_rx_unicast: 2,
        num_tx_unicast: 3,
        latency_unicast: u16::MAX,
    });
    check(Status::default());
    check(NotifySetpointsStopRequest { group_mask: 255, remain_valid_millisecs: u32::MAX });
    check(NotifySetpointsStopResponse::default());
    check(TakeoffRequest { group_mask: 0, height: 0.75, duration: Duration::new(3, 250_000_000) });
    check(TakeoffResponse::default());
    check(LandRequest { group_mask: 2, height: 0.0, duration: Duration::new(0, 1) });
    check(LandResponse::default());
}

#[test]
fn std_srvs() {
    check(EmptyRequest::default());
    check(EmptyResponse::default());
    check(TriggerRequest::default());
    check(TriggerResponse::new(true, ""));
    check(TriggerResponse::new(false, "not armed: battery low"));
    check(SetBoolRequest { data: true });
    check(SetBoolRequest { data: false });
    check(SetBoolResponse::new(true, "ok"));
}
