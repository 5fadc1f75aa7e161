//! `validate()` on messages as they would arrive from the network.

mod common;

use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::geometry_msgs::Point;
use coverage_msgs::std_msgs::Header;
use coverage_msgs::{Validate, ValidationError};

fn assignment() -> RegionAssignment {
    RegionAssignment {
        header: Header::new(Time::new(1, 0), "world"),
        region_index: 1,
        region_count: 2,
        hull: vec![Point::xy(0.0, 0.0), Point::xy(4.0, 0.0), Point::xy(4.0, 3.0), Point::xy(0.0, 3.0)],
        centroid: Point::xy(2.0, 1.5),
        area_m2: 12.0,
        robot_ids: vec![1, 2],
        robot_radii_m: vec![2.1, 2.39],
        robot_bases: vec![Point::xy(0.5, 0.5), Point::xy(3.5, 0.5)],
        grid_centres: vec![Point::xy(0.5, 0.5), Point::xy(1.5, 0.5)],
        grid_size_m: 1.0,
        maco_efficiency: 0.9,
        optimum_efficiency: f64::NAN,
        grid_indices: vec![0, 1],
        ..common::plan_fields()
    }
}

fn patch() -> DensityPatch {
    DensityPatch {
        header: Header::new(Time::new(1, 0), "world"),
        step: 3,
        robot_id: 1,
        region_index: 0,
        origin_x: -1.0,
        origin_y: -2.0,
        resolution_m: 0.1,
        raster_nx: 200,
        raster_ny: 150,
        ix0: 0,
        iy0: 0,
        width: 3,
        height: 2,
        values: vec![0.0; 6],
        robot_positions: vec![Point::xy(1.0, 2.0), Point::xy(3.0, 4.0)],
    }
}

fn field_of<T: Validate>(m: &T) -> String {
    m.validate().expect_err("must be rejected").field().to_owned()
}

#[test]
fn region_assignment_accepts_valid_and_nan_optimum() {
    let mut a = assignment();
    assert_eq!(a.validate(), Ok(()));
    a.optimum_efficiency = 0.95;
    assert_eq!(a.validate(), Ok(()));
    assert_eq!(a.robot_count(), 2);
}

#[test]
fn region_assignment_rejections_name_the_field() {
    type Mutation = Box<dyn Fn(&mut RegionAssignment)>;
    let cases: Vec<(&str, Mutation)> = vec![
        ("region_index", Box::new(|a| a.region_index = 3)),
        ("region_index", Box::new(|a| a.region_index = 0)),
        ("hull", Box::new(|a| a.hull.truncate(2))),
        ("hull", Box::new(|a| a.hull.reverse())), // clockwise
        ("hull[1].y", Box::new(|a| a.hull[1].y = f64::NAN)),
        ("centroid.x", Box::new(|a| a.centroid.x = f64::INFINITY)),
        ("area_m2", Box::new(|a| a.area_m2 = -1.0)),
        ("robot_radii_m", Box::new(|a| a.robot_radii_m.pop().map(|_| ()).unwrap())),
        ("robot_bases", Box::new(|a| a.robot_bases.push(Point::default()))),
        ("robot_radii_m[0]", Box::new(|a| a.robot_radii_m[0] = 0.0)),
        ("robot_bases[1].x", Box::new(|a| a.robot_bases[1].x = f64::NAN)),
        ("grid_centres[0].z", Box::new(|a| a.grid_centres[0].z = f64::NEG_INFINITY)),
        ("grid_size_m", Box::new(|a| a.grid_size_m = f64::NAN)),
        ("maco_efficiency", Box::new(|a| a.maco_efficiency = f64::NAN)),
        ("optimum_efficiency", Box::new(|a| a.optimum_efficiency = f64::INFINITY)),
        ("header.stamp.nanosec", Box::new(|a| a.header.stamp.nanosec = 1_000_000_000)),
        ("robot_ids", Box::new(|a| a.robot_ids[1] = 11)),
        ("robot_ids", Box::new(|a| a.robot_ids[0] = 0)),
        ("region_count", Box::new(|a| a.region_count = 11)),
        ("grid_indices", Box::new(|a| a.grid_indices.push(2))),
        ("grid_indices", Box::new(|a| a.grid_indices[1] = 200)),
        ("field_max", Box::new(|a| a.field_max.y = -1.0)),
        ("field_min.x", Box::new(|a| a.field_min.x = f64::NAN)),
        ("dt_s", Box::new(|a| a.dt_s = 0.0)),
        ("record_every_steps", Box::new(|a| a.record_every_steps = 0)),
        ("density_gain", Box::new(|a| a.density_gain = 1.5)),
        ("density_floor", Box::new(|a| a.density_floor = -0.1)),
        ("resolution_m", Box::new(|a| a.resolution_m = f64::NAN)),
        ("max_speed_mps", Box::new(|a| a.max_speed_mps = 0.0)),
        ("barrier_gain", Box::new(|a| a.barrier_gain = -1.0)),
        // Batteries off (capacity 0): every other battery field must be 0 too.
        ("battery_voltage_v", Box::new(|a| a.battery_voltage_v = 11.1)),
        ("battery_capacity_wh", Box::new(|a| a.battery_capacity_wh = f64::NAN)),
    ];
    for (field, mutate) in cases {
        let mut a = assignment();
        mutate(&mut a);
        assert_eq!(field_of(&a), field);
    }
    // Batteries on: each field in the range `adaptive.battery` allows.
    let on = |a: &mut RegionAssignment| {
        a.battery_capacity_wh = 2.0;
        a.battery_hover_power_w = 20.0;
        a.battery_travel_energy_j_per_m = 5.0;
        a.battery_reserve_fraction = 0.1;
        a.battery_charge_power_w = 40.0;
        a.battery_initial_spread_fraction = 0.9;
        a.battery_landing_radius_m = 0.05;
        a.battery_voltage_v = 11.1;
    };
    let mut a = assignment();
    on(&mut a);
    assert_eq!(a.validate(), Ok(()));
    let cases: Vec<(&str, Mutation)> = vec![
        ("battery_capacity_wh", Box::new(|a| a.battery_capacity_wh = -2.0)),
        ("battery_capacity_wh", Box::new(|a| a.battery_capacity_wh = 2e6)),
        ("battery_hover_power_w", Box::new(|a| a.battery_hover_power_w = 0.0)),
        ("battery_travel_energy_j_per_m", Box::new(|a| a.battery_travel_energy_j_per_m = -1.0)),
        ("battery_reserve_fraction", Box::new(|a| a.battery_reserve_fraction = 1.0)),
        ("battery_charge_power_w", Box::new(|a| a.battery_charge_power_w = f64::INFINITY)),
        ("battery_initial_spread_fraction", Box::new(|a| a.battery_initial_spread_fraction = 1.0)),
        ("battery_landing_radius_m", Box::new(|a| a.battery_landing_radius_m = 0.0)),
        ("battery_voltage_v", Box::new(|a| a.battery_voltage_v = -11.1)),
    ];
    for (field, mutate) in cases {
        let mut a = assignment();
        on(&mut a);
        mutate(&mut a);
        assert_eq!(field_of(&a), field);
    }
}

#[test]
fn density_patch_checks() {
    assert_eq!(patch().validate(), Ok(()));
    let mut p = patch();
    p.values.push(1.0);
    assert_eq!(p.validate(), Err(ValidationError::Length { field: "values".into(), expected: 6, actual: 7 }));
    let mut p = patch();
    p.values[4] = f64::NAN;
    assert_eq!(field_of(&p), "values[4]");
    let mut p = patch();
    p.robot_positions[1].y = f64::NAN;
    assert_eq!(field_of(&p), "robot_positions[1].y");
    let mut p = patch();
    p.robot_positions.clear();
    assert_eq!(p.validate(), Ok(()), "positions are optional");
    let mut p = patch();
    p.resolution_m = 0.0;
    assert_eq!(field_of(&p), "resolution_m");
    let mut p = patch();
    p.origin_y = f64::INFINITY;
    assert_eq!(field_of(&p), "origin_y");
    // width * height must not overflow into a match.
    let mut p = patch();
    p.width = u32::MAX;
    p.height = u32::MAX;
    assert_eq!(field_of(&p), "values");
    // Empty patch is consistent.
    let mut p = patch();
    p.width = 0;
    p.values.clear();
    assert_eq!(p.validate(), Ok(()));
}

#[test]
fn status_checks() {
    let s = RegionStatus { coverage_ratio: 0.5, ..Default::default() };
    assert_eq!(s.validate(), Ok(()));
    let s = RegionStatus { model_integral: f64::NAN, ..Default::default() };
    assert_eq!(field_of(&s), "model_integral");
    let c = ControllerStatus { mass: 2.0, input_age_s: 0.1, ..Default::default() };
    assert_eq!(c.validate(), Ok(()));
    let c = ControllerStatus { mass: f64::NAN, ..Default::default() };
    assert_eq!(field_of(&c), "mass");
    let c = ControllerStatus { input_age_s: -0.1, ..Default::default() };
    assert_eq!(field_of(&c), "input_age_s");
}

#[test]
fn error_is_a_std_error_with_a_readable_message() {
    let e: Box<dyn std::error::Error> = Box::new(patch_with_nan());
    assert_eq!(e.to_string(), "values[0]: not a finite number");
    let e = ValidationError::Length { field: "values".into(), expected: 6, actual: 7 };
    assert_eq!(e.to_string(), "values: length 7, expected 6");
}

fn patch_with_nan() -> ValidationError {
    let mut p = patch();
    p.values[0] = f64::NAN;
    p.validate().unwrap_err()
}

#[test]
fn battery_state_allows_unmeasured_nan_and_names_out_of_range_fields() {
    use coverage_msgs::sensor_msgs::BatteryState;
    let ok = BatteryState {
        voltage: 12.0,
        temperature: f32::NAN,
        current: f32::NAN,
        charge: 0.1,
        capacity: 0.2,
        design_capacity: f32::NAN,
        percentage: 0.5,
        power_supply_status: BatteryState::POWER_SUPPLY_STATUS_CHARGING,
        present: true,
        ..Default::default()
    };
    assert_eq!(ok.validate(), Ok(()));
    assert_eq!(field_of(&BatteryState { percentage: 1.5, ..ok.clone() }), "percentage");
    assert_eq!(field_of(&BatteryState { charge: -0.1, ..ok.clone() }), "charge");
    assert_eq!(field_of(&BatteryState { voltage: f32::INFINITY, ..ok.clone() }), "voltage");
    assert_eq!(field_of(&BatteryState { power_supply_status: 5, ..ok.clone() }), "power_supply_status");
    assert_eq!(field_of(&BatteryState { power_supply_health: 9, ..ok.clone() }), "power_supply_health");
    assert_eq!(field_of(&BatteryState { power_supply_technology: 9, ..ok }), "power_supply_technology");
}

mod crazyswarm {
    use coverage_msgs::builtin_interfaces::{Duration, Time};
    use coverage_msgs::crazyflie_interfaces::{
        FullState, LandRequest, NotifySetpointsStop, Status, Takeoff, TakeoffRequest,
    };
    use coverage_msgs::geometry_msgs::{Transform, TransformStamped, Vector3};
    use coverage_msgs::std_msgs::Header;
    use coverage_msgs::std_srvs::{Empty, SetBool, SetBoolResponse, Trigger, TriggerResponse, MAX_MESSAGE_BYTES};
    use coverage_msgs::tf2_msgs::{TFMessage, MAX_FRAME_ID_BYTES, MAX_TRANSFORMS};
    use coverage_msgs::{RosService, Validate, ValidationError};

    fn tf(n: usize) -> TFMessage {
        TFMessage {
            transforms: (0..n)
                .map(|i| TransformStamped {
                    header: Header::new(Time::new(1, 0), "world"),
                    child_frame_id: format!("cf{i}"),
                    transform: Transform { translation: Vector3::new(i as f64, 0.0, 0.5), ..Default::default() },
                })
                .collect(),
        }
    }

    #[test]
    fn non_finite_floats_are_refused_with_the_field_named() {
        let mut f = FullState::default();
        f.validate().unwrap();
        f.acc.z = f64::NAN;
        assert_eq!(f.validate(), Err(ValidationError::NotFinite { field: "acc.z".into() }));
        f.acc.z = 0.0;
        f.pose.orientation.x = f64::INFINITY;
        assert_eq!(f.validate().unwrap_err().field(), "pose.orientation.x");
        f.pose.orientation.x = 0.0;
        f.twist.angular.y = f64::NEG_INFINITY;
        assert_eq!(f.validate().unwrap_err().field(), "twist.angular.y");

        let mut s = Status { battery_voltage: 3.9, supervisor_info: 0xffff, pm_state: 200, ..Default::default() };
        s.validate().unwrap();
        s.battery_voltage = f32::NAN;
        assert_eq!(s.validate().unwrap_err().field(), "battery_voltage");

        let mut t = tf(3);
        t.validate().unwrap();
        t.transforms[1].transform.translation.y = f64::NAN;
        assert_eq!(t.validate().unwrap_err().field(), "transforms[1].transform.translation.y");
        let mut t = tf(2);
        t.transforms[0].transform.rotation.w = 0.0;
        assert_eq!(t.validate().unwrap_err().field(), "transforms[0].transform.rotation.w");
    }

    #[test]
    fn takeoff_and_land_requests() {
        let mut r = TakeoffRequest { group_mask: 0, height: 0.5, duration: Duration::new(2, 0) };
        r.validate().unwrap();
        r.height = f32::INFINITY;
        assert_eq!(r.validate(), Err(ValidationError::NotFinite { field: "height".into() }));
        r.height = -0.1;
        assert!(matches!(r.validate(), Err(ValidationError::OutOfRange { field, .. }) if field == "height"));
        r.height = 0.5;
        r.duration = Duration::new(1, 1_000_000_000);
        assert_eq!(r.validate().unwrap_err().field(), "duration.nanosec");
        r.duration = Duration::new(-1, 0);
        assert_eq!(r.validate().unwrap_err().field(), "duration.sec");
        let l = LandRequest { group_mask: 1, height: f32::NAN, duration: Duration::new(1, 0) };
        assert_eq!(l.validate().unwrap_err().field(), "height");
        LandRequest { height: 0.0, ..l }.validate().unwrap();
    }

    #[test]
    fn oversize_tf_messages_are_refused() {
        tf(MAX_TRANSFORMS).validate().unwrap();
        let e = tf(MAX_TRANSFORMS + 1).validate().unwrap_err();
        assert_eq!(e, ValidationError::TooLong { field: "transforms".into(), max: 1024, actual: 1025 });
        assert_eq!(e.to_string(), "transforms: length 1025, at most 1024 allowed");

        let mut t = tf(4);
        t.transforms[3].child_frame_id = "x".repeat(MAX_FRAME_ID_BYTES);
        t.validate().unwrap();
        t.transforms[3].child_frame_id.push('x');
        assert_eq!(
            t.validate(),
            Err(ValidationError::TooLong {
                field: "transforms[3].child_frame_id".into(),
                max: MAX_FRAME_ID_BYTES,
                actual: MAX_FRAME_ID_BYTES + 1
            })
        );
        let mut t = tf(1);
        t.transforms[0].header.frame_id = "w".repeat(10_000);
        assert_eq!(t.validate().unwrap_err().field(), "transforms[0].header.frame_id");
    }

    #[test]
    fn service_responses_bound_their_message() {
        TriggerResponse::new(true, "x".repeat(MAX_MESSAGE_BYTES)).validate().unwrap();
        let e = TriggerResponse::new(false, "x".repeat(MAX_MESSAGE_BYTES + 1)).validate().unwrap_err();
        assert_eq!(e.field(), "message");
        let e = SetBoolResponse::new(false, "y".repeat(MAX_MESSAGE_BYTES + 1)).validate().unwrap_err();
        assert_eq!(e.field(), "message");
    }

    #[test]
    fn service_type_names() {
        assert_eq!(<Trigger as RosService>::TYPE_NAME, "std_srvs/srv/Trigger");
        assert_eq!(<Empty as RosService>::REQUEST_TYPE_NAME, "std_srvs/srv/Empty_Request");
        assert_eq!(<SetBool as RosService>::RESPONSE_TYPE_NAME, "std_srvs/srv/SetBool_Response");
        assert_eq!(
            (<Takeoff as RosService>::PACKAGE, <Takeoff as RosService>::NAME),
            ("crazyflie_interfaces", "Takeoff")
        );
        assert_eq!(
            <NotifySetpointsStop as RosService>::REQUEST_TYPE_NAME,
            "crazyflie_interfaces/srv/NotifySetpointsStop_Request"
        );
        // Every service named here has its request and response hashed (type_hash::SERVICES).
        let hashes = coverage_msgs::type_hash::all_type_hashes().unwrap();
        for name in [
            <Trigger as RosService>::REQUEST_TYPE_NAME,
            <Empty as RosService>::RESPONSE_TYPE_NAME,
            <SetBool as RosService>::REQUEST_TYPE_NAME,
            <Takeoff as RosService>::RESPONSE_TYPE_NAME,
            <NotifySetpointsStop as RosService>::REQUEST_TYPE_NAME,
            <coverage_msgs::crazyflie_interfaces::Land as RosService>::REQUEST_TYPE_NAME,
        ] {
            assert!(hashes.contains_key(name), "{name}");
        }
    }
}
