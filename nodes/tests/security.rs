//! DDS Security (`--features security`): a keystore from `coverage_nodes::keystore`, every node
//! with its own enclave (one participant each). A secured lockstep run equals the headless run
//! with unauthenticated participants (plain RustDDS here, rclpy on Fast DDS without security
//! plugins) trying to read, command a robot and set a parameter; another enclave's node cannot
//! publish a robot's command or send parameter requests; expired and wrongly signed credentials
//! are refused with a clear error; only the operator enclave may call the operator services and
//! only swarm_sim's serve them. Domains 150–159.
#![cfg(feature = "security")]

mod common;

use common::*;
use coverage_core::experiment::run_one;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::geometry_msgs::{PoseArray, TwistStamped};
use coverage_nodes::cli::RosArgs;
use coverage_nodes::density_server::{run_density_server, DensityOptions};
use coverage_nodes::keystore::{enclave_dir, grants, Keystore, Period, Role};
use coverage_nodes::ros::{context, secure_context, RosNode};
use coverage_nodes::sim::SimOptions;
use coverage_nodes::{qos, topics, NodeError};
use futures::StreamExt;
use ros2_client::{Context, Name, ServiceMapping, ServiceTypeName};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

const ROBOTS: usize = 6;
const REGIONS: usize = 3;

/// A fresh temporary directory for this test, removed when the returned guard drops (also when
/// the test fails).
fn temp_dir(name: &str) -> TempDir {
    let d = std::env::temp_dir().join(format!("coverage-swarm-security-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    TempDir(d)
}

struct TempDir(PathBuf);

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A keystore with every enclave of the paper scenario's swarm (6 robots, ℓ = 3), in
/// `<dir>/keystore`.
fn swarm_keystore(name: &str) -> (TempDir, PathBuf) {
    let dir = temp_dir(name);
    let root = dir.join("keystore");
    Keystore::new(&root).create_swarm(ROBOTS, REGIONS, Period::default()).expect("keystore");
    (dir, root)
}

fn sctx(domain: u16, ks: &Path, role: &Role) -> Result<Context, NodeError> {
    let e = role.enclave();
    secure_context(domain, &e, &enclave_dir(ks, &e))
}

/// The paper scenario (ℓ = 3, start 0) for `duration` s, every node in its own secured
/// participant; `during` runs beside the sim (an intruder) until the sim is done (the Notify
/// fires) and its result is returned.
async fn secured_run<T, Fut>(
    domain: u16,
    ks: &Path,
    duration: f64,
    during: impl FnOnce(Arc<tokio::sync::Notify>) -> Fut,
) -> (SimRunParts, T)
where
    T: Send + 'static,
    Fut: std::future::Future<Output = T> + Send + 'static,
{
    let cfg = config(duration);
    let plan = plan(cfg, REGIONS, 0);
    let stop = Stop::new();
    let c_alloc = sctx(domain, ks, &Role::Allocator).unwrap();
    let alloc = spawn_allocator(&c_alloc, &plan, &stop);
    let c_dens: Vec<_> = (1..=REGIONS).map(|j| sctx(domain, ks, &Role::DensityServer(j)).unwrap()).collect();
    // Density servers under the names their permissions give (`/region_J/density_server`), set
    // explicitly as a launch spec does.
    let dens: Vec<_> = c_dens
        .iter()
        .enumerate()
        .map(|(j, c)| {
            let ros = RosArgs {
                namespace: Some(format!("/region_{}", j + 1)),
                node_name: Some("density_server".into()),
                ..RosArgs::default()
            };
            let (c, sig) = (c.clone(), stop.signal());
            tokio::spawn(async move {
                run_density_server(&c, DensityOptions { region: j + 1, ros, ..DensityOptions::default() }, sig)
                    .await
                    .expect("density")
            })
        })
        .collect();
    let c_ctl: Vec<_> = (1..=ROBOTS).map(|i| sctx(domain, ks, &Role::Controller(i)).unwrap()).collect();
    let ctls: Vec<_> =
        c_ctl.iter().enumerate().map(|(i, c)| spawn_controller(c, i + 1, Duration::from_secs(60), &stop)).collect();
    let done = Arc::new(tokio::sync::Notify::new());
    let intruder = tokio::spawn(during(done.clone()));
    let c_sim = sctx(domain, ks, &Role::Sim).unwrap();
    // swarm_sim's writer gate on (the default): it reads `ros_discovery_info` with a reader of
    // its own beside ros2-client's, so the run fails unless both readers of one topic in one
    // secured participant get their samples; the permissions keep the intruders out before it.
    let sim = run_sim(&c_sim, &plan, SimOptions::default(), Stop::new().signal()).await.expect("sim");
    done.notify_one();
    let t = intruder.await.unwrap();
    stop.fire();
    alloc.await.unwrap();
    for d in dens {
        d.await.unwrap();
    }
    let controllers: Vec<_> = futures::future::join_all(ctls).await.into_iter().map(Result::unwrap).collect();
    (SimRunParts { plan, sim, stale: controllers.iter().map(|c| c.stale_events).sum() }, t)
}

struct SimRunParts {
    plan: Arc<coverage_nodes::plan::Plan>,
    sim: coverage_nodes::sim::SimOutcome,
    stale: u64,
}

/// The record equals the headless `run_one` in every field but the engine and the wall time.
fn assert_equals_headless(r: &SimRunParts, duration: f64) {
    assert!(r.sim.completed);
    assert_eq!((r.sim.cmd_timeouts, r.sim.status_timeouts, r.sim.nonfinite_cmds, r.sim.malformed), (0, 0, 0, 0));
    assert_eq!(r.stale, 0);
    let cfg = &r.plan.selection.config;
    let reference = run_one(cfg, &r.plan.prepared, REGIONS, 0, duration);
    let mut same = r.sim.record.clone();
    same.engine = reference.engine.clone();
    same.wall_time_s = reference.wall_time_s;
    assert_eq!(same, reference);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn secured_lockstep_run_equals_the_headless_run_and_a_plain_participant_gets_nothing_in() {
    let (_dir, ks) = swarm_keystore("lockstep");
    let duration = 2.0;
    let dt = config(duration).simulation.dt_s;
    let steps = (duration / dt).round() as i64;
    let received = Arc::new(AtomicUsize::new(0));
    let rec2 = received.clone();
    // A plain RustDDS participant on the same domain: reads the poses and robot 2's commands,
    // publishes robot 1 commands of 1 m/s for every step (stamps guessed: k·dt), and asks robot
    // 1's controller to set its approach gain.
    let intruder = move |stop2: Arc<tokio::sync::Notify>| async move {
        let ctx = context(150).unwrap();
        let mut node = RosNode::new(&ctx, "/", "intruder").unwrap();
        let poses = node.subscription::<PoseArray>(topics::POSES, &qos::stream()).unwrap();
        // Robot 2's commands (reading robot 1's would count the intruder's own samples).
        let cmds_in = node.subscription::<TwistStamped>(&topics::cmd_vel(2), &qos::stream()).unwrap();
        let cmd = node.publisher::<TwistStamped>(&topics::cmd_vel(1), &qos::stream()).unwrap();
        let client = node
            .node
            .create_client::<ros2_client::rcl_interfaces::SetParametersRequest, ros2_client::rcl_interfaces::SetParametersResponse>(
                ServiceMapping::Enhanced,
                &Name::new("/robot_1/coverage_controller", "set_parameters").unwrap(),
                &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
                qos::stream(),
                qos::stream(),
            )
            .unwrap();
        let req = ros2_client::rcl_interfaces::SetParametersRequest {
            parameter: vec![ros2_client::parameters::Parameter {
                name: "approach_gain_per_s".into(),
                value: ros2_client::parameters::ParameterValue::Double(0.02),
            }
            .into()],
        };
        let (mut p, mut c) = (Box::pin(poses.async_stream()), Box::pin(cmds_in.async_stream()));
        let mut k = 0i64;
        let mut tick = tokio::time::interval(Duration::from_millis(5));
        let mut service_answered = false;
        let mut seen_poses_pub = 0usize;
        let mut call = Box::pin(client.async_call_service(req));
        loop {
            tokio::select! {
                _ = stop2.notified() => break,
                Some(_) = p.next() => { rec2.fetch_add(1, Ordering::SeqCst); }
                Some(_) = c.next() => { rec2.fetch_add(1, Ordering::SeqCst); }
                r = &mut call, if !service_answered => { service_answered = r.is_ok(); if !service_answered { break; } }
                _ = tick.tick() => {
                    let ns = (k.rem_euclid(steps) as f64 * dt * 1e9).round() as i64;
                    let mut m = TwistStamped::default();
                    m.header.frame_id = "world".into();
                    m.header.stamp = Time { sec: (ns / 1_000_000_000) as i32, nanosec: (ns % 1_000_000_000) as u32 };
                    m.twist.linear.x = 1.0;
                    let _ = cmd.publish(m);
                    k += 1;
                    seen_poses_pub = seen_poses_pub.max(node.node.publisher_count(topics::POSES));
                }
            }
        }
        let subs_of_cmd = node.node.subscription_count(&topics::cmd_vel(1));

        drop((p, c, call));
        drop((poses, cmds_in, cmd));
        node.shutdown().await;
        (service_answered, seen_poses_pub, subs_of_cmd, k)
    };
    let (run, (answered, poses_pubs, cmd_subs, sent)) = secured_run(150, &ks, duration, intruder).await;
    assert!(sent > 100, "the intruder sent {sent} commands");
    assert_eq!(received.load(Ordering::SeqCst), 0, "a plain participant received secured samples");
    assert_eq!(poses_pubs, 0, "a plain participant discovered the /swarm/poses writer");
    assert_eq!(cmd_subs, 0, "a plain participant discovered a /robot_1/cmd_vel reader");
    assert!(!answered, "a plain participant's set_parameters was answered");
    // Robot 1 was not moved and its gain not changed: the run equals the headless one.
    assert_equals_headless(&run, duration);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn another_enclave_may_not_command_another_robot_nor_send_parameter_requests() {
    let (_dir, ks) = swarm_keystore("enclave");
    let ctx = sctx(151, &ks, &Role::Controller(2)).unwrap();
    let mut node = RosNode::new(&ctx, "/robot_2", "coverage_controller").unwrap();
    // Its own command: allowed (so the refusals below are about the topic, not the node).
    assert!(node.publisher::<TwistStamped>(&topics::cmd_vel(2), &qos::stream()).is_ok());
    let e = node
        .publisher::<TwistStamped>(&topics::cmd_vel(1), &qos::stream())
        .err()
        .expect("robot 2 publishing robot 1's cmd_vel");
    assert!(e.to_string().contains("security"), "{e}");
    let e = node.publisher::<PoseArray>(topics::POSES, &qos::stream()).err().expect("a controller publishing poses");
    assert!(e.to_string().contains("security"), "{e}");
    let client = node.node.create_client::<ros2_client::rcl_interfaces::SetParametersRequest, ros2_client::rcl_interfaces::SetParametersResponse>(
        ServiceMapping::Enhanced,
        &Name::new("/robot_1/coverage_controller", "set_parameters").unwrap(),
        &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
        qos::stream(),
        qos::stream(),
    );
    assert!(client.is_err(), "a controller may not send parameter requests");
    node.shutdown().await;
    drop(ctx);
    // The operator may.
    let ctx = sctx(151, &ks, &Role::Operator).unwrap();
    let mut node = RosNode::new(&ctx, "/", "operator").unwrap();
    let client = node.node.create_client::<ros2_client::rcl_interfaces::SetParametersRequest, ros2_client::rcl_interfaces::SetParametersResponse>(
        ServiceMapping::Enhanced,
        &Name::new("/robot_1/coverage_controller", "set_parameters").unwrap(),
        &ServiceTypeName::new("rcl_interfaces", "SetParameters"),
        qos::stream(),
        qos::stream(),
    );
    assert!(client.is_ok(), "{:?}", client.err());
    drop(client);
    assert!(
        node.publisher::<TwistStamped>(&topics::cmd_vel(1), &qos::stream()).is_err(),
        "the operator may not command"
    );
    node.shutdown().await;
}

/// A std_srvs/Trigger client or server of `name` in `node`: whether the enclave may create it
/// (its requests' writer and replies' reader, or the reverse).
fn trigger_endpoint(node: &mut RosNode, name: &str, server: bool) -> Result<(), String> {
    use coverage_msgs::std_srvs::{TriggerRequest, TriggerResponse};
    use coverage_nodes::driver::endpoint::Wire;
    let (name, ty) = (Name::parse(name).unwrap(), ServiceTypeName::new("std_srvs", "Trigger"));
    let (m, q) = (ServiceMapping::Enhanced, qos::service());
    if server {
        let s = node.node.create_server::<Wire<TriggerRequest>, Wire<TriggerResponse>>(m, &name, &ty, q.clone(), q);
        s.map(drop).map_err(|e| format!("{e:?}"))
    } else {
        let c = node.node.create_client::<Wire<TriggerRequest>, Wire<TriggerResponse>>(m, &name, &ty, q.clone(), q);
        c.map(drop).map_err(|e| format!("{e:?}"))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_the_operator_may_call_the_operator_services_and_only_the_sim_serve_them() {
    let (_dir, ks) = swarm_keystore("operator-services");
    let services = [coverage_nodes::operator::EMERGENCY_STOP.to_owned(), coverage_nodes::operator::go_home(2)];
    for role in [Role::Operator, Role::Sim, Role::Controller(2), Role::Viz] {
        let ctx = sctx(154, &ks, &role).unwrap();
        let mut node = RosNode::new(&ctx, "/", "operator_services_probe").unwrap();
        for s in &services {
            let client = trigger_endpoint(&mut node, s, false);
            assert_eq!(client.is_ok(), role == Role::Operator, "{role:?}: client of {s}: {client:?}");
            let server = trigger_endpoint(&mut node, s, true);
            assert_eq!(server.is_ok(), role == Role::Sim, "{role:?}: server of {s}: {server:?}");
        }
        node.shutdown().await;
        drop(ctx);
    }
}

#[test]
fn expired_or_wrongly_signed_credentials_are_refused_with_a_clear_error() {
    let dir = temp_dir("credentials");
    let ks = Keystore::new(dir.join("keystore"));
    ks.create(Period::default()).unwrap();
    let other = Keystore::new(dir.join("other"));
    other.create(Period::default()).unwrap();
    let sim = grants(&Role::Sim, ROBOTS, REGIONS);
    let valid = Period::default();
    let expired = Period { start_days: -20, days: 10 };
    let refused = |enclave: &str, ks: &Keystore| -> String {
        match secure_context(152, enclave, &enclave_dir(&ks.root, enclave)) {
            Ok(_) => panic!("enclave {enclave}: credentials accepted"),
            Err(e) => e.to_string(),
        }
    };
    // A valid enclave starts (the control).
    ks.create_enclave("/swarm_sim", &sim, valid, valid).unwrap();
    secure_context(152, "/swarm_sim", &enclave_dir(&ks.root, "/swarm_sim")).expect("valid credentials");
    // An expired certificate.
    ks.create_enclave("/task_allocator", &grants(&Role::Allocator, ROBOTS, REGIONS), expired, valid).unwrap();
    let m = refused("/task_allocator", &ks);
    assert!(m.contains("/task_allocator") && m.contains("has expired"), "{m}");
    // Expired permissions.
    ks.create_enclave("/swarm_viz", &grants(&Role::Viz, ROBOTS, REGIONS), valid, expired).unwrap();
    let m = refused("/swarm_viz", &ks);
    assert!(m.contains("/swarm_viz") && m.contains("credentials refused"), "{m}");
    // A certificate of another CA.
    let d = enclave_dir(&ks.root, "/swarm_sim");
    let o = other.create_enclave("/swarm_sim", &sim, valid, valid).unwrap();
    std::fs::copy(o.join("cert.pem"), d.join("cert.pem")).unwrap();
    std::fs::copy(o.join("key.pem"), d.join("key.pem")).unwrap();
    let m = refused("/swarm_sim", &ks);
    assert!(m.contains("does not verify against identity CA"), "{m}");
    // Permissions signed by another CA.
    let e = ks.create_enclave("/operator", &grants(&Role::Operator, ROBOTS, REGIONS), valid, valid).unwrap();
    other
        .sign_with(
            &e.join("permissions.xml"),
            &e.join("permissions.p7s"),
            &other.root.join("public/ca.cert.pem"),
            &other.root.join("private/ca.key.pem"),
        )
        .unwrap();
    let m = refused("/operator", &ks);
    assert!(m.contains("/operator") && m.contains("credentials refused"), "{m}");
    // A governance document changed after signing.
    let e = ks
        .create_enclave("/region_1/density_server", &grants(&Role::DensityServer(1), ROBOTS, REGIONS), valid, valid)
        .unwrap();
    let g = std::fs::read_to_string(e.join("governance.p7s")).unwrap();
    std::fs::write(
        e.join("governance.p7s"),
        g.replacen("<allow_unauthenticated_participants>false", "<allow_unauthenticated_participants>true", 1),
    )
    .unwrap();
    let m = refused("/region_1/density_server", &ks);
    assert!(m.contains("credentials refused"), "{m}");
}

/// rclpy from the project's venv (`bash scripts/setup-venv.sh`; the test command creates it with
/// the interop tests, before this test runs).
fn venv_python() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    assert!(p.exists(), "{} missing: run `bash scripts/setup-venv.sh` first (the test command does)", p.display());
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unauthenticated_rclpy_participant_sees_nothing_moves_no_robot_sets_no_parameter() {
    let (_dir, ks) = swarm_keystore("rclpy");
    let duration = 2.0;
    let dt = config(duration).simulation.dt_s;
    let steps = (duration / dt).round() as i64;
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/interop/security_intruder.py");
    let mut child = tokio::process::Command::new(venv_python())
        .arg(&script)
        .arg(steps.to_string())
        .arg(dt.to_string())
        .env("ROS_DOMAIN_ID", "153")
        .env_remove("ROS_SECURITY_ENABLE")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .expect("rclpy intruder");
    let stdin = child.stdin.take().unwrap();
    let (run, out) = secured_run(153, &ks, duration, move |done: Arc<tokio::sync::Notify>| async move {
        done.notified().await;
        drop(stdin);
        tokio::time::timeout(Duration::from_secs(30), child.wait_with_output()).await.expect("intruder ends").unwrap()
    })
    .await;
    assert!(out.status.success(), "intruder: {:?}", out.status);
    let line = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value = serde_json::from_str(line.trim().lines().last().unwrap_or("")).expect(&line);
    assert!(v["sent"].as_u64().unwrap() > 100, "{v}");
    assert_eq!((v["poses"].as_u64(), v["cmd_vel"].as_u64()), (Some(0), Some(0)), "rclpy received secured samples: {v}");
    assert_eq!(v["services"], false, "rclpy saw robot 1's parameter services: {v}");
    assert_eq!(v["set_answered"], false, "{v}");
    let nodes: Vec<&str> = v["nodes"].as_array().unwrap().iter().filter_map(|n| n.as_str()).collect();
    assert!(!nodes.iter().any(|n| n.contains("swarm_sim") || n.contains("coverage_controller")), "rclpy saw {nodes:?}");
    assert_equals_headless(&run, duration);
}

#[test]
fn a_node_binary_under_enforce_refuses_to_start_without_valid_credentials() {
    let dir = temp_dir("binary");
    let ks = Keystore::new(dir.join("keystore"));
    ks.create(Period::default()).unwrap();
    ks.create_enclave(
        "/task_allocator",
        &grants(&Role::Allocator, ROBOTS, REGIONS),
        Period { start_days: -20, days: 10 },
        Period::default(),
    )
    .unwrap();
    let cfg = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/paper.yaml");
    let run = |enclave: &str, strategy: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_task_allocator"))
            .args(["--config", cfg.to_str().unwrap(), "--scenario", SCENARIO, "--ros-args", "--enclave", enclave])
            .env("ROS_DOMAIN_ID", "154")
            .env("ROS_SECURITY_ENABLE", "true")
            .env("ROS_SECURITY_KEYSTORE", &ks.root)
            .env("ROS_SECURITY_STRATEGY", strategy)
            .output()
            .unwrap()
    };
    // No enclave directory: Enforce refuses (exit 2) and names it.
    let out = run("/swarm_sim", "Enforce");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("Enforce") && err.contains("enclaves/swarm_sim"), "{err}");
    // An expired certificate: refused under either strategy (exit 1), saying so.
    for strategy in ["Enforce", "Permissive"] {
        let out = run("/task_allocator", strategy);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{strategy}: {err}");
        assert!(err.contains("has expired") && err.contains("/task_allocator"), "{strategy}: {err}");
    }
}
