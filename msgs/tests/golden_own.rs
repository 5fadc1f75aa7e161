//! Hand-written golden bytes for the project's own messages and for Crazyswarm2's
//! `crazyflie_interfaces` and `tf2_msgs` (rclpy cannot serialize them without building the interface
//! packages; the venv's wheels do not include them). Derived from the plain CDR (XCDR1) little-endian rules, byte by
//! byte, not from this crate:
//! - the payload follows a 4-byte encapsulation header `00 01 00 00` (CDR_LE, no options);
//! - each primitive is aligned to its size (1, 4 or 8), counted from the start of the payload;
//! - a string is a u32 length including the NUL, the bytes, and the NUL;
//! - a sequence is a u32 element count, then the elements (each aligned as usual);
//! - a nested struct adds no alignment of its own; a bool is one byte.
//!
//! Offsets in the comments are payload offsets (after the header).

mod common;

use common::{bytes, decode_wire, encode_wire};
use coverage_msgs::builtin_interfaces::Duration;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::crazyflie_interfaces::{
    FullState, LandRequest, NotifySetpointsStopRequest, Status, TakeoffRequest, TakeoffResponse,
};
use coverage_msgs::geometry_msgs::{Point, Pose, Quaternion, Transform, TransformStamped, Twist, Vector3};
use coverage_msgs::std_msgs::Header;
use coverage_msgs::tf2_msgs::TFMessage;
use coverage_msgs::{RosMessage, Validate};

fn assert_bytes_eq(actual: &[u8], expected: &[u8]) {
    if let Some(i) = actual.iter().zip(expected).position(|(a, b)| a != b) {
        panic!(
            "first difference at wire byte {i} (payload offset {}): {:#04x} vs {:#04x}",
            i as i64 - 4,
            actual[i],
            expected[i]
        );
    }
    assert_eq!(actual.len(), expected.len(), "lengths differ");
}

#[test]
fn region_assignment_bytes() {
    let msg = RegionAssignment {
        header: Header::new(Time::new(1, 2), "map"),
        region_index: 1,
        region_count: 3,
        hull: vec![Point::xy(0.0, 0.0), Point::xy(2.0, 0.0), Point::xy(0.0, 1.0)],
        centroid: Point::xy(0.5, 0.25),
        area_m2: 1.0,
        robot_ids: vec![7],
        robot_radii_m: vec![2.5],
        robot_bases: vec![Point::xy(-1.0, 0.5)],
        grid_centres: vec![],
        grid_size_m: 0.5,
        maco_efficiency: 0.75,
        optimum_efficiency: f64::NAN,
        scenario: "ab".into(),
        start: 2,
        plan_version: 1,
        robot_count: 8,
        target_count: 5,
        grid_indices: vec![],
        field_min: Point::xy(-0.5, -0.5),
        field_max: Point::xy(19.5, 19.5),
        dt_s: 0.25,
        record_every_steps: 5,
        density_floor: 0.125,
        density_gain: 0.5,
        density_sigma_m: 0.25,
        sensing_rate_per_s: 2.5,
        recovery_rate_per_s: 0.0625,
        resolution_m: 0.125,
        approach_gain_per_s: 1.0,
        collision_distance_m: 0.15625,
        barrier_gain: 10.0,
        max_speed_mps: 1.0,
        targets_seed: 178,
        kmeans_seed: 28,
        maco_seed: 7,
        bases_seed: 1,
        battery_capacity_wh: 2.0,
        battery_hover_power_w: 20.0,
        battery_travel_energy_j_per_m: 5.0,
        battery_reserve_fraction: 0.125,
        battery_charge_power_w: 40.0,
        battery_initial_spread_fraction: 0.5,
        battery_landing_radius_m: 0.0625,
        battery_voltage_v: 12.0,
    };
    let expected = bytes(&[
        "00 01 00 00",             // encapsulation: CDR_LE, options 0
        "01 00 00 00",             // 0: header.stamp.sec = 1 (int32)
        "02 00 00 00",             // 4: header.stamp.nanosec = 2 (uint32)
        "04 00 00 00",             // 8: header.frame_id length = 3 + NUL
        "6d 61 70 00",             // 12: "map" NUL
        "01 00 00 00",             // 16: region_index = 1
        "03 00 00 00",             // 20: region_count = 3
        "03 00 00 00",             // 24: hull: 3 points
        "00 00 00 00",             // 28: padding to 8 for float64
        "00 00 00 00 00 00 00 00", // 32: hull[0].x = 0.0
        "00 00 00 00 00 00 00 00", // 40: hull[0].y = 0.0
        "00 00 00 00 00 00 00 00", // 48: hull[0].z = 0.0
        "00 00 00 00 00 00 00 40", // 56: hull[1].x = 2.0 (0x4000000000000000)
        "00 00 00 00 00 00 00 00", // 64: hull[1].y
        "00 00 00 00 00 00 00 00", // 72: hull[1].z
        "00 00 00 00 00 00 00 00", // 80: hull[2].x
        "00 00 00 00 00 00 f0 3f", // 88: hull[2].y = 1.0 (0x3ff0000000000000)
        "00 00 00 00 00 00 00 00", // 96: hull[2].z
        "00 00 00 00 00 00 e0 3f", // 104: centroid.x = 0.5
        "00 00 00 00 00 00 d0 3f", // 112: centroid.y = 0.25
        "00 00 00 00 00 00 00 00", // 120: centroid.z
        "00 00 00 00 00 00 f0 3f", // 128: area_m2 = 1.0
        "01 00 00 00",             // 136: robot_ids: 1 element
        "07 00 00 00",             // 140: robot_ids[0] = 7
        "01 00 00 00",             // 144: robot_radii_m: 1 element
        "00 00 00 00",             // 148: padding to 8
        "00 00 00 00 00 00 04 40", // 152: robot_radii_m[0] = 2.5 (0x4004000000000000)
        "01 00 00 00",             // 160: robot_bases: 1 point
        "00 00 00 00",             // 164: padding to 8
        "00 00 00 00 00 00 f0 bf", // 168: robot_bases[0].x = -1.0
        "00 00 00 00 00 00 e0 3f", // 176: robot_bases[0].y = 0.5
        "00 00 00 00 00 00 00 00", // 184: robot_bases[0].z
        "00 00 00 00",             // 192: grid_centres: 0 points
        "00 00 00 00",             // 196: padding to 8 (even after an empty sequence)
        "00 00 00 00 00 00 e0 3f", // 200: grid_size_m = 0.5
        "00 00 00 00 00 00 e8 3f", // 208: maco_efficiency = 0.75 (0x3fe8000000000000)
        "00 00 00 00 00 00 f8 7f", // 216: optimum_efficiency = NaN (0x7ff8000000000000)
        "03 00 00 00",             // 224: scenario length = 2 + NUL
        "61 62 00",                // 228: "ab" NUL
        "00",                      // 231: padding to 4
        "02 00 00 00",             // 232: start = 2
        "01 00 00 00",             // 236: plan_version = 1
        "08 00 00 00",             // 240: robot_count = 8
        "05 00 00 00",             // 244: target_count = 5
        "00 00 00 00",             // 248: grid_indices: 0 elements
        "00 00 00 00",             // 252: padding to 8
        "00 00 00 00 00 00 e0 bf", // 256: field_min.x = -0.5
        "00 00 00 00 00 00 e0 bf", // 264: field_min.y
        "00 00 00 00 00 00 00 00", // 272: field_min.z
        "00 00 00 00 00 80 33 40", // 280: field_max.x = 19.5 (0x4033800000000000)
        "00 00 00 00 00 80 33 40", // 288: field_max.y
        "00 00 00 00 00 00 00 00", // 296: field_max.z
        "00 00 00 00 00 00 d0 3f", // 304: dt_s = 0.25
        "05 00 00 00",             // 312: record_every_steps = 5
        "00 00 00 00",             // 316: padding to 8
        "00 00 00 00 00 00 c0 3f", // 320: density_floor = 0.125
        "00 00 00 00 00 00 e0 3f", // 328: density_gain = 0.5
        "00 00 00 00 00 00 d0 3f", // 336: density_sigma_m = 0.25
        "00 00 00 00 00 00 04 40", // 344: sensing_rate_per_s = 2.5
        "00 00 00 00 00 00 b0 3f", // 352: recovery_rate_per_s = 0.0625
        "00 00 00 00 00 00 c0 3f", // 360: resolution_m = 0.125
        "00 00 00 00 00 00 f0 3f", // 368: approach_gain_per_s = 1.0
        "00 00 00 00 00 00 c4 3f", // 376: collision_distance_m = 0.15625 (0x3fc4000000000000)
        "00 00 00 00 00 00 24 40", // 384: barrier_gain = 10.0
        "00 00 00 00 00 00 f0 3f", // 392: max_speed_mps = 1.0
        "b2 00 00 00 00 00 00 00", // 400: targets_seed = 178 (uint64)
        "1c 00 00 00 00 00 00 00", // 408: kmeans_seed = 28
        "07 00 00 00 00 00 00 00", // 416: maco_seed = 7
        "01 00 00 00 00 00 00 00", // 424: bases_seed = 1
        "00 00 00 00 00 00 00 40", // 432: battery_capacity_wh = 2.0
        "00 00 00 00 00 00 34 40", // 440: battery_hover_power_w = 20.0 (0x4034000000000000)
        "00 00 00 00 00 00 14 40", // 448: battery_travel_energy_j_per_m = 5.0 (0x4014000000000000)
        "00 00 00 00 00 00 c0 3f", // 456: battery_reserve_fraction = 0.125
        "00 00 00 00 00 00 44 40", // 464: battery_charge_power_w = 40.0 (0x4044000000000000)
        "00 00 00 00 00 00 e0 3f", // 472: battery_initial_spread_fraction = 0.5
        "00 00 00 00 00 00 b0 3f", // 480: battery_landing_radius_m = 0.0625
        "00 00 00 00 00 00 28 40", // 488: battery_voltage_v = 12.0 (0x4028000000000000)
    ]); // 496 bytes of payload
    assert_eq!(expected.len(), 4 + 496);
    assert_bytes_eq(&encode_wire(&msg), &expected);

    let mut back: RegionAssignment = decode_wire(&expected);
    assert!(back.optimum_efficiency.is_nan());
    assert!(back.validate().is_ok(), "{:?}", back.validate());
    // NaN != NaN: compare the rest.
    let mut msg = msg;
    back.optimum_efficiency = 0.0;
    msg.optimum_efficiency = 0.0;
    assert_eq!(back, msg);
    assert_eq!(RegionAssignment::TYPE_NAME, "coverage_swarm_msgs/msg/RegionAssignment");
}

#[test]
fn density_patch_bytes() {
    let msg = DensityPatch {
        header: Header::new(Time::new(-1, 500_000_000), ""),
        step: 42,
        robot_id: 5,
        region_index: 2,
        origin_x: -10.0,
        origin_y: 2.5,
        resolution_m: 0.125,
        raster_nx: 300,
        raster_ny: 65536,
        ix0: -3,
        iy0: 4,
        width: 3,
        height: 2,
        values: vec![0.0, 1.0, -0.5, 0.25, 2.0, -0.125],
        robot_positions: vec![Point { x: 1.5, y: -2.0, z: 0.0 }],
    };
    let expected = bytes(&[
        "00 01 00 00",             // encapsulation: CDR_LE, options 0
        "ff ff ff ff",             // 0: header.stamp.sec = -1
        "00 65 cd 1d",             // 4: header.stamp.nanosec = 500000000 (0x1dcd6500)
        "01 00 00 00",             // 8: header.frame_id length = 0 + NUL
        "00",                      // 12: "" NUL
        "00 00 00",                // 13: padding to 8 for uint64
        "2a 00 00 00 00 00 00 00", // 16: step = 42
        "05 00 00 00",             // 24: robot_id = 5
        "02 00 00 00",             // 28: region_index = 2
        "00 00 00 00 00 00 24 c0", // 32: origin_x = -10.0 (0xc024000000000000)
        "00 00 00 00 00 00 04 40", // 40: origin_y = 2.5
        "00 00 00 00 00 00 c0 3f", // 48: resolution_m = 0.125 (0x3fc0000000000000)
        "2c 01 00 00",             // 56: raster_nx = 300 (0x12c)
        "00 00 01 00",             // 60: raster_ny = 65536 (0x10000)
        "fd ff ff ff",             // 64: ix0 = -3
        "04 00 00 00",             // 68: iy0 = 4
        "03 00 00 00",             // 72: width = 3
        "02 00 00 00",             // 76: height = 2
        "06 00 00 00",             // 80: values: 6 elements
        "00 00 00 00",             // 84: padding to 8
        "00 00 00 00 00 00 00 00", // 88: values[0] = 0.0   cell (-3, 4)
        "00 00 00 00 00 00 f0 3f", // 96: values[1] = 1.0   cell (-2, 4)
        "00 00 00 00 00 00 e0 bf", // 104: values[2] = -0.5  cell (-1, 4)
        "00 00 00 00 00 00 d0 3f", // 112: values[3] = 0.25 cell (-3, 5)
        "00 00 00 00 00 00 00 40", // 120: values[4] = 2.0  cell (-2, 5)
        "00 00 00 00 00 00 c0 bf", // 128: values[5] = -0.125 cell (-1, 5)
        "01 00 00 00",             // 136: robot_positions: 1 element
        "00 00 00 00",             // 140: padding to 8
        "00 00 00 00 00 00 f8 3f", // 144: robot_positions[0].x = 1.5
        "00 00 00 00 00 00 00 c0", // 152: robot_positions[0].y = -2.0
        "00 00 00 00 00 00 00 00", // 160: robot_positions[0].z = 0.0
    ]); // 168 bytes of payload
    assert_eq!(expected.len(), 4 + 168);
    assert_bytes_eq(&encode_wire(&msg), &expected);
    let back: DensityPatch = decode_wire(&expected);
    assert_eq!(back, msg);
    assert!(back.validate().is_ok());
    assert_eq!(back.get(-1, 5), Some(-0.125));
    assert_eq!(back.get(-2, 4), Some(1.0));
    assert_eq!(back.get(0, 4), None);
}

#[test]
fn region_status_bytes() {
    let msg = RegionStatus {
        header: Header::new(Time::new(3, 0), "ab"),
        step: 1000,
        region_index: 0,
        coverage_ratio: 0.5,
        density_integral: 12.0,
        model_integral: 16.0,
    };
    let expected = bytes(&[
        "00 01 00 00",             // encapsulation
        "03 00 00 00",             // 0: stamp.sec = 3
        "00 00 00 00",             // 4: stamp.nanosec = 0
        "03 00 00 00",             // 8: frame_id length = 2 + NUL
        "61 62 00",                // 12: "ab" NUL
        "00",                      // 15: padding to 8 for uint64
        "e8 03 00 00 00 00 00 00", // 16: step = 1000
        "00 00 00 00",             // 24: region_index = 0
        "00 00 00 00",             // 28: padding to 8
        "00 00 00 00 00 00 e0 3f", // 32: coverage_ratio = 0.5
        "00 00 00 00 00 00 28 40", // 40: density_integral = 12.0 (0x4028000000000000)
        "00 00 00 00 00 00 30 40", // 48: model_integral = 16.0 (0x4030000000000000)
    ]);
    assert_bytes_eq(&encode_wire(&msg), &expected);
    assert_eq!(decode_wire::<RegionStatus>(&expected), msg);
}

#[test]
fn controller_status_bytes() {
    let msg = ControllerStatus {
        header: Header::new(Time::new(0, 0), "r"),
        robot_id: 3,
        step: 9,
        inside_region: true,
        mass: 1.5,
        qp_solves: 100,
        qp_fallbacks: 2,
        stale_events: 0,
        input_age_s: 0.25,
        qp_clamped: 90,
        qp_solved: 8,
        qp_almost_solved: 1,
        qp_binding_rows_total: 12,
        qp_max_iterations: 7,
    };
    let expected = bytes(&[
        "00 01 00 00",             // encapsulation
        "00 00 00 00 00 00 00 00", // 0: stamp = 0 s, 0 ns
        "02 00 00 00",             // 8: frame_id length = 1 + NUL
        "72 00",                   // 12: "r" NUL
        "00 00",                   // 14: padding to 4
        "03 00 00 00",             // 16: robot_id = 3
        "00 00 00 00",             // 20: padding to 8
        "09 00 00 00 00 00 00 00", // 24: step = 9
        "01",                      // 32: inside_region = true
        "00 00 00 00 00 00 00",    // 33: padding to 8
        "00 00 00 00 00 00 f8 3f", // 40: mass = 1.5
        "64 00 00 00 00 00 00 00", // 48: qp_solves = 100
        "02 00 00 00 00 00 00 00", // 56: qp_fallbacks = 2
        "00 00 00 00 00 00 00 00", // 64: stale_events = 0
        "00 00 00 00 00 00 d0 3f", // 72: input_age_s = 0.25
        "5a 00 00 00 00 00 00 00", // 80: qp_clamped = 90
        "08 00 00 00 00 00 00 00", // 88: qp_solved = 8
        "01 00 00 00 00 00 00 00", // 96: qp_almost_solved = 1
        "0c 00 00 00 00 00 00 00", // 104: qp_binding_rows_total = 12
        "07 00 00 00",             // 112: qp_max_iterations = 7 (uint32)
    ]); // 116 bytes of payload
    assert_bytes_eq(&encode_wire(&msg), &expected);
    assert_eq!(decode_wire::<ControllerStatus>(&expected), msg);
}

/// Encodes `msg`, compares with `expected` (header included), decodes `expected` back to `msg`.
fn check_bytes<T>(msg: &T, expected: &[u8])
where
    T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
{
    assert_bytes_eq(&encode_wire(msg), expected);
    assert_eq!(&decode_wire::<T>(expected), msg);
}

#[test]
fn full_state_bytes() {
    let msg = FullState {
        header: Header::new(Time::new(1, 2), "cf1"),
        pose: Pose { position: Point::new(1.0, -2.0, 0.5), orientation: Quaternion::IDENTITY },
        twist: Twist { linear: Vector3::new(0.25, 0.0, 0.0), angular: Vector3::new(0.0, 0.0, -0.5) },
        acc: Vector3::new(0.0, 0.0, 9.75),
    };
    let expected = bytes(&[
        "00 01 00 00",             // encapsulation
        "01 00 00 00",             // 0: header.stamp.sec = 1
        "02 00 00 00",             // 4: header.stamp.nanosec = 2
        "04 00 00 00",             // 8: header.frame_id length = 3 + NUL
        "63 66 31 00",             // 12: "cf1" NUL; ends at 16, already 8-aligned
        "00 00 00 00 00 00 f0 3f", // 16: pose.position.x = 1.0
        "00 00 00 00 00 00 00 c0", // 24: pose.position.y = -2.0
        "00 00 00 00 00 00 e0 3f", // 32: pose.position.z = 0.5
        "00 00 00 00 00 00 00 00", // 40: pose.orientation.x
        "00 00 00 00 00 00 00 00", // 48: pose.orientation.y
        "00 00 00 00 00 00 00 00", // 56: pose.orientation.z
        "00 00 00 00 00 00 f0 3f", // 64: pose.orientation.w = 1.0
        "00 00 00 00 00 00 d0 3f", // 72: twist.linear.x = 0.25
        "00 00 00 00 00 00 00 00", // 80: twist.linear.y
        "00 00 00 00 00 00 00 00", // 88: twist.linear.z
        "00 00 00 00 00 00 00 00", // 96: twist.angular.x
        "00 00 00 00 00 00 00 00", // 104: twist.angular.y
        "00 00 00 00 00 00 e0 bf", // 112: twist.angular.z = -0.5
        "00 00 00 00 00 00 00 00", // 120: acc.x
        "00 00 00 00 00 00 00 00", // 128: acc.y
        "00 00 00 00 00 80 23 40", // 136: acc.z = 9.75 (0x4023800000000000)
    ]);
    assert_eq!(expected.len(), 4 + 144);
    check_bytes(&msg, &expected);
    assert_eq!(FullState::TYPE_NAME, "crazyflie_interfaces/msg/FullState");
    msg.validate().unwrap();
}

#[test]
fn status_bytes() {
    let msg = Status {
        header: Header::new(Time::new(3, 4), "cf12"),
        supervisor_info: Status::SUPERVISOR_INFO_IS_ARMED | Status::SUPERVISOR_INFO_CAN_FLY,
        battery_voltage: 3.75,
        pm_state: Status::PM_STATE_CHARGING,
        rssi: 40,
        num_rx_broadcast: 100,
        num_tx_broadcast: 200,
        num_rx_unicast: 0x1234_5678,
        num_tx_unicast: 7,
        latency_unicast: 513,
    };
    let expected = bytes(&[
        "00 01 00 00", // encapsulation
        "03 00 00 00", // 0: header.stamp.sec = 3
        "04 00 00 00", // 4: header.stamp.nanosec = 4
        "05 00 00 00", // 8: header.frame_id length = 4 + NUL
        "63 66 31 32", // 12: "cf12"
        "00",          // 16: NUL
        "00",          // 17: padding to 2
        "0a 00",       // 18: supervisor_info = IS_ARMED | CAN_FLY = 10 (uint16)
        "00 00 70 40", // 20: battery_voltage = 3.75 (float32 0x40700000)
        "01",          // 24: pm_state = PM_STATE_CHARGING
        "28",          // 25: rssi = 40
        "00 00",       // 26: padding to 4
        "64 00 00 00", // 28: num_rx_broadcast = 100
        "c8 00 00 00", // 32: num_tx_broadcast = 200
        "78 56 34 12", // 36: num_rx_unicast = 0x12345678
        "07 00 00 00", // 40: num_tx_unicast = 7
        "01 02",       // 44: latency_unicast = 513 (uint16); payload ends at 46
    ]);
    check_bytes(&msg, &expected);
    assert!(msg.supervisor(Status::SUPERVISOR_INFO_CAN_FLY));
    assert!(!msg.supervisor(Status::SUPERVISOR_INFO_IS_FLYING));
    msg.validate().unwrap();
}

#[test]
fn crazyflie_service_bytes() {
    let takeoff = TakeoffRequest { group_mask: 3, height: 0.5, duration: Duration::new(2, 500_000_000) };
    check_bytes(
        &takeoff,
        &bytes(&[
            "00 01 00 00", // encapsulation
            "03",          // 0: group_mask = 3
            "00 00 00",    // 1: padding to 4
            "00 00 00 3f", // 4: height = 0.5 (float32 0x3f000000)
            "02 00 00 00", // 8: duration.sec = 2
            "00 65 cd 1d", // 12: duration.nanosec = 500000000 (0x1dcd6500)
        ]),
    );
    let land = LandRequest { group_mask: 0, height: 0.0, duration: Duration::new(1, 0) };
    check_bytes(&land, &bytes(&["00 01 00 00", "00", "00 00 00", "00 00 00 00", "01 00 00 00", "00 00 00 00"]));
    let stop = NotifySetpointsStopRequest { group_mask: 1, remain_valid_millisecs: 100 };
    check_bytes(&stop, &bytes(&["00 01 00 00", "01", "00 00 00", "64 00 00 00"]));
    // An empty response is rosidl's one placeholder byte.
    check_bytes(&TakeoffResponse::default(), &bytes(&["00 01 00 00", "00"]));
}

#[test]
fn tf_message_bytes() {
    let msg = TFMessage {
        transforms: vec![
            TransformStamped {
                header: Header::new(Time::new(5, 6), "world"),
                child_frame_id: "cf1".into(),
                transform: Transform { translation: Vector3::new(1.0, -2.0, 0.5), rotation: Quaternion::IDENTITY },
            },
            TransformStamped {
                header: Header::new(Time::new(5, 6), ""),
                child_frame_id: "cf".into(),
                transform: Transform {
                    translation: Vector3::default(),
                    rotation: Quaternion { x: 0.0, y: 0.0, z: 0.6, w: 0.8 },
                },
            },
        ],
    };
    let expected = bytes(&[
        "00 01 00 00",             // encapsulation
        "02 00 00 00",             // 0: transforms: 2 elements
        "05 00 00 00",             // 4: [0].header.stamp.sec = 5
        "06 00 00 00",             // 8: [0].header.stamp.nanosec = 6
        "06 00 00 00",             // 12: [0].header.frame_id length = 5 + NUL
        "77 6f 72 6c 64 00",       // 16: "world" NUL
        "00 00",                   // 22: padding to 4
        "04 00 00 00",             // 24: [0].child_frame_id length = 3 + NUL
        "63 66 31 00",             // 28: "cf1" NUL; ends at 32, 8-aligned
        "00 00 00 00 00 00 f0 3f", // 32: [0].transform.translation.x = 1.0
        "00 00 00 00 00 00 00 c0", // 40: translation.y = -2.0
        "00 00 00 00 00 00 e0 3f", // 48: translation.z = 0.5
        "00 00 00 00 00 00 00 00", // 56: rotation.x
        "00 00 00 00 00 00 00 00", // 64: rotation.y
        "00 00 00 00 00 00 00 00", // 72: rotation.z
        "00 00 00 00 00 00 f0 3f", // 80: rotation.w = 1.0
        "05 00 00 00",             // 88: [1].header.stamp.sec = 5
        "06 00 00 00",             // 92: [1].header.stamp.nanosec = 6
        "01 00 00 00",             // 96: [1].header.frame_id length = 0 + NUL
        "00",                      // 100: NUL
        "00 00 00",                // 101: padding to 4
        "03 00 00 00",             // 104: [1].child_frame_id length = 2 + NUL
        "63 66 00",                // 108: "cf" NUL
        "00",                      // 111: padding to 8
        "00 00 00 00 00 00 00 00", // 112: [1].transform.translation.x
        "00 00 00 00 00 00 00 00", // 120: translation.y
        "00 00 00 00 00 00 00 00", // 128: translation.z
        "00 00 00 00 00 00 00 00", // 136: rotation.x
        "00 00 00 00 00 00 00 00", // 144: rotation.y
        "33 33 33 33 33 33 e3 3f", // 152: rotation.z = 0.6 (0x3fe3333333333333)
        "9a 99 99 99 99 99 e9 3f", // 160: rotation.w = 0.8 (0x3fe999999999999a)
    ]);
    assert_eq!(expected.len(), 4 + 168);
    check_bytes(&msg, &expected);
    assert_eq!(TFMessage::TYPE_NAME, "tf2_msgs/msg/TFMessage");
    msg.validate().unwrap();
    check_bytes(&TFMessage::default(), &bytes(&["00 01 00 00", "00 00 00 00"]));
}
