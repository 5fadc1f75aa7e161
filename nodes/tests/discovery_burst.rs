//! The command gate's `ros_discovery_info` reader keeps a participant's announcement through a
//! burst of other participants' announcements that arrives before the reader is drained.
//!
//! RustDDS keeps one sample cache per topic in a participant, shared by all of its readers of the
//! topic and bounded by the largest reader depth across every writer of this keyless topic. A
//! participant announces itself once more for every entity it creates, so a start-up floods the
//! topic; a gate reader of depth 64 lost a controller's last announcement that way in a
//! Crazyswarm2 mission, and that robot's commands were held for good.

use coverage_msgs::rmw_dds_common::{Gid, NodeEntitiesInfo, ParticipantEntitiesInfo};
use coverage_nodes::qos;
use coverage_nodes::ros::RosNode;
use coverage_nodes::sim::gate::{discovery_info_depth, ANNOUNCEMENTS_PER_PARTICIPANT};
use futures::StreamExt;
use ros2_client::{Context, ContextOptions, MessageTypeName, Subscription};
use std::time::Duration;

const DOMAIN: u16 = 178;
/// Other participants' announcements in the burst: four times the old depth of 64.
const BURST: usize = 4 * ANNOUNCEMENTS_PER_PARTICIPANT;

fn context() -> Context {
    Context::with_options(ContextOptions::new().domain_id(DOMAIN)).unwrap()
}

fn topic(ctx: &Context) -> ros2_client::dds::rustdds::Topic {
    ctx.create_topic(
        "ros_discovery_info".to_owned(),
        MessageTypeName::new("rmw_dds_common", "ParticipantEntitiesInfo"),
        &qos::latched(1),
    )
    .unwrap()
}

fn info(gid: u8, name: &str) -> ParticipantEntitiesInfo {
    let g = Gid::new([gid; 16]);
    ParticipantEntitiesInfo {
        gid: g,
        node_entities_info_seq: vec![NodeEntitiesInfo {
            node_namespace: "/".into(),
            node_name: name.into(),
            reader_gid_seq: Vec::new(),
            writer_gid_seq: vec![g],
        }],
    }
}

/// Takes from `sub` until `want` names a node, within 20 s; the names taken, in order.
async fn until(sub: &Subscription<ParticipantEntitiesInfo>, want: &str) -> Vec<String> {
    let mut seen = Vec::new();
    let mut stream = Box::pin(sub.async_stream());
    let found = tokio::time::timeout(Duration::from_secs(20), async {
        while let Some(Ok((m, _))) = stream.next().await {
            let names: Vec<String> = m.node_entities_info_seq.iter().map(|n| n.node_name.clone()).collect();
            let hit = names.iter().any(|n| n == want);
            seen.extend(names);
            if hit {
                return;
            }
        }
    })
    .await;
    assert!(found.is_ok(), "{want} not received within 20 s; received {seen:?}");
    seen
}

/// Every sample `sub` holds now (without waiting).
fn take_all(sub: &Subscription<ParticipantEntitiesInfo>) -> Vec<String> {
    let mut names = Vec::new();
    while let Ok(Some((m, _))) = sub.take() {
        names.extend(m.node_entities_info_seq.into_iter().map(|n| n.node_name));
    }
    names
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_gate_reader_keeps_an_announcement_through_a_burst_of_others() {
    // The reader side: a participant with a watcher (read all along, depth 1, as ros2-client's
    // own graph reader) and the gate's reader at the depth swarm_sim and the bridge use for a
    // small graph, not read until the burst is over.
    let reader_ctx = context();
    let mut reader = RosNode::new(&reader_ctx, "/", "gate_test").unwrap();
    let t = topic(&reader_ctx);
    let watcher = reader.node.create_subscription::<ParticipantEntitiesInfo>(&t, Some(qos::latched(1))).unwrap();
    let depth = discovery_info_depth(3 + 2 + 8);
    let gate = reader.node.create_subscription::<ParticipantEntitiesInfo>(&t, Some(qos::latched(depth))).unwrap();

    // One participant announces a controller once.
    let ctl_ctx = context();
    let mut ctl = RosNode::new(&ctl_ctx, "/", "announcer").unwrap();
    let ctl_pub =
        ctl.node.create_publisher::<ParticipantEntitiesInfo>(&topic(&ctl_ctx), Some(qos::latched(1))).unwrap();
    ctl_pub.wait_for_subscription(&ctl.node).await;
    ctl_pub.publish(info(1, "coverage_controller")).unwrap();
    until(&watcher, "coverage_controller").await;

    // Another floods the topic after it.
    let flood_ctx = context();
    let mut flood = RosNode::new(&flood_ctx, "/", "flooder").unwrap();
    let flood_pub =
        flood.node.create_publisher::<ParticipantEntitiesInfo>(&topic(&flood_ctx), Some(qos::latched(1))).unwrap();
    flood_pub.wait_for_subscription(&flood.node).await;
    for k in 0..BURST {
        flood_pub.publish(info(2, &format!("node_{k}"))).unwrap();
    }
    until(&watcher, &format!("node_{}", BURST - 1)).await;

    // The gate's reader still holds the controller's announcement.
    let held = take_all(&gate);
    assert!(
        held.iter().any(|n| n == "coverage_controller"),
        "depth {depth}: the controller's announcement was evicted by {BURST} later ones; the reader held {} samples, first {:?}",
        held.len(),
        held.first()
    );
}
