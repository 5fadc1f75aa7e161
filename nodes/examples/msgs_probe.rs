//! The Rust side of `tests/interop/test_own_msgs.py`: publishes samples of the project's four own
//! message types on the project's topics, with the topic table's QoS, and prints every sample it
//! published as one line `published <topic> <JSON>` on stdout, so that a ROS 2 subscriber (rclpy
//! with the generated `coverage_swarm_msgs`) can check it received exactly these values.
//!
//! ```sh
//! msgs_probe --config config/paper.yaml --scenario clustered-heterogeneous --regions 3
//! ```
//!
//! The samples:
//! - the plan's region assignments on `/swarm/region_assignments`, as `task_allocator` publishes
//!   them (the same function makes them);
//! - step 0 of region 1's density server, from its own core fed with that assignment and the robots
//!   at their bases: the patch of the region's first robot on its `/robot_N/density_patch` and the
//!   status on `/region_1/status`;
//! - a controller status on `/robot_1/controller_status` and a density patch on
//!   `/robot_K/density_patch` (K: a robot of another region) with edge values in every field:
//!   integers near their type's limits, negative raster indices, −0.0, subnormal and large doubles,
//!   a non-ASCII frame id.
//!
//! Each stream sample is published once a subscription to its topic has been discovered (reliable
//! writers then deliver it; the assignments are latched). The probe then stays up until SIGINT or
//! SIGTERM, or `--linger-s` seconds. ROS_DOMAIN_ID as for the nodes; floats print as JSON numbers
//! (shortest round-trip form, NaN as null).

use clap::Parser;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment, RegionStatus};
use coverage_msgs::geometry_msgs::Point;
use coverage_msgs::std_msgs::Header;
use coverage_nodes::bin_support::main_with;
use coverage_nodes::cli::{parse_or_exit, shutdown_signal, ScenarioArgs};
use coverage_nodes::conv::pose_array;
use coverage_nodes::density_server::core::DensityCore;
use coverage_nodes::error::NodeError;
use coverage_nodes::plan::{Plan, Selection};
use coverage_nodes::ros::RosNode;
use coverage_nodes::topics;
use coverage_nodes::window::{StepWindow, DEFAULT_MAX_AHEAD_STEPS, DEFAULT_RESYNC_AFTER};
use ros2_client::Context;
use serde::Serialize;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(name = "msgs_probe", about = "Publishes the project's own message types and prints what it published")]
struct Cli {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Seconds to wait for each stream topic's subscriber, and then to stay up.
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    linger_s: f64,
}

/// What the probe sends: (topic, sample) per type, assignments first.
struct Samples {
    assignments: Vec<RegionAssignment>,
    patches: Vec<(String, DensityPatch)>,
    status: (String, RegionStatus),
    controller: (String, ControllerStatus),
}

fn samples(plan: &Plan) -> Result<Samples, NodeError> {
    let assignments = plan.region_assignments(Time::ZERO);
    let first = assignments.first().ok_or_else(|| NodeError::Plan("the plan has no region".into()))?;
    // Region 1's density server at step 0, from its own core.
    let mut core = DensityCore::new(1, StepWindow::new(DEFAULT_MAX_AHEAD_STEPS, DEFAULT_RESYNC_AFTER));
    core.on_assignment(first).map_err(|e| NodeError::Plan(format!("region 1's assignment: {e}")))?;
    let (bases, _) = plan.allocate();
    let out = core
        .on_poses(pose_array(&bases, Time::ZERO))
        .map_err(|e| NodeError::Plan(format!("region 1's step 0: {e}")))?
        .ok_or_else(|| NodeError::Plan("region 1's density server produced nothing at step 0".into()))?;
    let (robot, patch) = out.patches.first().cloned().ok_or_else(|| NodeError::Plan("no patch at step 0".into()))?;
    let status = out.status.ok_or_else(|| NodeError::Plan("no region status at step 0".into()))?;
    // A robot of another region (or the next one) carries the edge-valued patch.
    let other =
        assignments.iter().skip(1).find_map(|a| a.robot_ids.first().copied()).unwrap_or(if robot == 1 { 2 } else { 1 });
    let edge_header = Header { stamp: Time { sec: i32::MAX, nanosec: 999_999_999 }, frame_id: "wörld ✓".into() };
    let edge_patch = DensityPatch {
        header: edge_header.clone(),
        step: u64::MAX - 1,
        robot_id: other,
        region_index: u32::MAX,
        origin_x: -0.0,
        origin_y: -1.5e300,
        resolution_m: 5e-324,
        raster_nx: u32::MAX - 2,
        raster_ny: 1 << 31,
        ix0: i32::MIN,
        iy0: -7,
        width: 3,
        height: 2,
        values: vec![0.0, 1.0, 0.1 + 0.2, f64::MIN_POSITIVE, f64::MAX, -0.0],
        robot_positions: vec![Point { x: 1e-310, y: -2.5, z: -0.0 }, Point { x: 123456.789, y: 0.0, z: 1.0 }],
    };
    let controller = ControllerStatus {
        header: edge_header,
        robot_id: u32::MAX,
        step: u64::MAX,
        inside_region: true,
        mass: -1.0 / 3.0,
        qp_solves: (1 << 53) + 1,
        qp_fallbacks: 1 << 40,
        stale_events: 3,
        input_age_s: 5e-324,
        qp_clamped: u64::MAX - 2,
        qp_solved: 7,
        qp_almost_solved: 0,
        qp_binding_rows_total: 0xDEAD_BEEF_CAFE,
        qp_max_iterations: u32::MAX - 1,
    };
    Ok(Samples {
        assignments,
        patches: vec![
            (topics::density_patch(robot as usize), patch),
            (topics::density_patch(other as usize), edge_patch),
        ],
        status: (topics::region_status(1), status),
        controller: (topics::controller_status(1), controller),
    })
}

fn print_published<M: Serialize>(topic: &str, m: &M) -> Result<(), NodeError> {
    let json = serde_json::to_string(m).map_err(|e| NodeError::Run(format!("{topic}: to JSON: {e}")))?;
    println!("published {topic} {json}");
    Ok(())
}

/// Publishes `m` on `topic` once the publisher has matched a subscription (within `wait`).
async fn publish_stream<M: coverage_msgs::RosMessage + Serialize + Clone + std::fmt::Debug>(
    node: &mut RosNode,
    l: usize,
    topic: &str,
    m: &M,
    wait: Duration,
) -> Result<ros2_client::Publisher<M>, NodeError> {
    let p = node.publisher::<M>(topic, &topics::qos_of(topic, l))?;
    // The writer's own match (not the graph's discovery of a reader): a volatile sample published
    // before the match is lost to that reader.
    tokio::time::timeout(wait, p.wait_for_subscription(&node.node))
        .await
        .map_err(|_| NodeError::Run(format!("{topic}: no subscription within {} s", wait.as_secs_f64())))?;
    p.publish(m.clone()).map_err(|e| NodeError::Run(format!("{topic}: publishing failed: {e:?}")))?;
    print_published(topic, m)?;
    Ok(p)
}

async fn run(ctx: &Context, plan: &Plan, linger: Duration) -> Result<(), NodeError> {
    let s = samples(plan)?;
    let l = plan.l();
    let mut node = RosNode::new(ctx, "/", "msgs_probe")?;
    let assign = node.publisher::<RegionAssignment>(topics::ASSIGNMENTS, &topics::qos_of(topics::ASSIGNMENTS, l))?;
    for a in &s.assignments {
        assign.publish(a.clone()).map_err(|e| NodeError::Run(format!("publishing an assignment: {e:?}")))?;
        print_published(topics::ASSIGNMENTS, a)?;
    }
    let mut keep = Vec::new();
    for (topic, p) in &s.patches {
        keep.push(publish_stream(&mut node, l, topic, p, linger).await?);
    }
    let status = publish_stream(&mut node, l, &s.status.0, &s.status.1, linger).await?;
    let controller = publish_stream(&mut node, l, &s.controller.0, &s.controller.1, linger).await?;
    println!("published all");
    if tokio::time::timeout(linger, shutdown_signal()).await.is_err() {
        log::warn!("no SIGINT/SIGTERM within --linger-s {} s: stopping", linger.as_secs_f64());
    }
    drop((assign, keep, status, controller));
    node.shutdown().await;
    Ok(())
}

fn main() -> ExitCode {
    let (cli, _ros): (Cli, _) = parse_or_exit(std::env::args().collect());
    main_with(
        "msgs_probe",
        move || {
            if !(cli.linger_s.is_finite() && cli.linger_s > 0.0 && cli.linger_s <= 3600.0) {
                return Err(NodeError::Usage(format!("--linger-s {}: must be in (0, 3600]", cli.linger_s)));
            }
            Ok((Selection::load(&cli.scenario)?.prepare()?, Duration::from_secs_f64(cli.linger_s)))
        },
        |ctx, (plan, linger)| async move {
            let r = run(&ctx, &plan, linger).await;
            (ctx, r)
        },
    )
}
