//! The operator's services over DDS: a real-time run of the whole system in-process; a probe
//! node calls `/swarm/emergency_stop` (std_srvs/Trigger, ros2-client's enhanced service mapping,
//! as rclpy on Fast DDS) once the robots move, gets the reply, and sees every robot's pose stop
//! changing while the run goes on to its end and writes its record; a subscriber that joins
//! after the stop gets the latched state. Domain 175.

mod common;

use common::*;
use coverage_msgs::diagnostic_msgs::DiagnosticArray;
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_msgs::std_srvs::{TriggerRequest, TriggerResponse};
use coverage_nodes::driver::endpoint::Wire;
use coverage_nodes::operator;
use coverage_nodes::ros::RosNode;
use coverage_nodes::sim::{Mode, SimOptions};
use coverage_nodes::{qos, topics};
use futures::StreamExt;
use ros2_client::{Name, ServiceMapping, ServiceTypeName};
use std::time::Duration;

const DOMAIN: u16 = 175;

fn positions(p: &PoseArray) -> Vec<(f64, f64)> {
    p.poses.iter().map(|q| (q.position.x, q.position.y)).collect()
}

/// The next `/swarm/poses` sample, within 30 s.
async fn next<I, E: std::fmt::Debug>(
    st: &mut (impl futures::Stream<Item = Result<(PoseArray, I), E>> + Unpin),
) -> PoseArray {
    let (p, _) =
        tokio::time::timeout(Duration::from_secs(30), st.next()).await.expect("poses within 30 s").unwrap().unwrap();
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn emergency_stop_over_dds_stills_every_robot_and_the_run_ends_with_its_record() {
    let plan = plan(config(8.0), 3, 0);
    let n = plan.selection.robots;
    let opts = SimOptions { mode: Mode::Realtime, progress: false, ..SimOptions::default() };
    let (tx, rx) = tokio::sync::oneshot::channel();
    let run = run_system(DOMAIN, plan.clone(), opts, Duration::from_secs(60), move |ctx| async move {
        // The probe runs beside the sim: run_system awaits the sim after this returns.
        tokio::spawn(async move {
            let mut node = RosNode::new(&ctx, "/", "operator_probe").unwrap();
            let poses = node.subscription::<PoseArray>(topics::POSES, &qos::stream()).unwrap();
            let client = node
                .node
                .create_client::<Wire<TriggerRequest>, Wire<TriggerResponse>>(
                    ServiceMapping::Enhanced,
                    &Name::parse(operator::EMERGENCY_STOP).unwrap(),
                    &ServiceTypeName::new("std_srvs", "Trigger"),
                    qos::service(),
                    qos::service(),
                )
                .unwrap();
            let mut st = Box::pin(poses.async_stream());
            // The robots move: two successive samples differ.
            let mut prev = positions(&next(&mut st).await);
            loop {
                let p = positions(&next(&mut st).await);
                if p != prev {
                    break;
                }
                prev = p;
            }
            // A request written before the client matched the server is lost (volatile): one
            // call a second until a reply comes (ros2-client's wait_for_service did not always
            // return here although the server was discovered).
            let mut reply = None;
            for _ in 0..20 {
                let id = client.async_send_request(Wire(TriggerRequest::default())).await.expect("request written");
                if let Ok(r) = tokio::time::timeout(Duration::from_secs(1), client.async_receive_response(id)).await {
                    reply = Some(r.expect("the reply decodes").0);
                    break;
                }
            }
            let reply = reply.expect("a reply of /swarm/emergency_stop within 20 s");
            // Samples sent before the reply may still be in flight: skip a few, then every
            // later step holds the same positions while the stamps go on.
            for _ in 0..5 {
                next(&mut st).await;
            }
            let first = next(&mut st).await;
            let mut held = 0;
            for _ in 0..25 {
                let p = next(&mut st).await;
                assert!(p.header.stamp > first.header.stamp, "the run goes on");
                assert_eq!(positions(&p), positions(&first), "a robot moved after the emergency stop");
                held += 1;
            }
            // A subscriber that joins now gets the latched state. (RustDDS may deliver the
            // writer's earlier sample first; the current one follows at once.)
            let state = node.subscription::<DiagnosticArray>(operator::STATE_TOPIC, &qos::latched(1)).unwrap();
            let mut ss = Box::pin(state.async_stream());
            let mut seen = Vec::new();
            while seen.last().is_none_or(|m: &String| m != "emergency_stopped") {
                let (s, _) = tokio::time::timeout(Duration::from_secs(10), ss.next())
                    .await
                    .unwrap_or_else(|_| panic!("the latched operator state: only {seen:?}"))
                    .unwrap()
                    .unwrap();
                seen.push(s.status[0].message.clone());
            }
            drop(ss);
            let s = seen.last().cloned().unwrap_or_default();
            let _ = tx.send((reply, held, s, positions(&first).len()));
            drop(st);
            drop((poses, client, state));
            node.shutdown().await;
        });
    })
    .await;
    let (reply, held, state, robots) = rx.await.expect("the probe finished");
    assert!(reply.success, "{reply:?}");
    assert!(reply.message.contains("emergency"), "{reply:?}");
    assert_eq!((held, robots), (25, n));
    assert_eq!(state, "emergency_stopped");
    assert!(run.sim.completed, "the run goes on to its end");
    assert_eq!(run.sim.steps, 400, "8 s of 20 ms steps");
}
