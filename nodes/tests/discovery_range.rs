//! `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (no static peers): a node advertises only loopback
//! locators, so no other host can reach it, and the nodes of its own host still find it.

use coverage_msgs::geometry_msgs::PoseStamped;
use coverage_nodes::cli::{Discovery, DiscoveryRange};
use coverage_nodes::qos;
use coverage_nodes::ros::{context_with, RosNode};
use futures::StreamExt;
use ros2_client::dds::rustdds::RTPSEntity;
use std::time::Duration;

/// The unicast locators other participants have discovered for the writers of `prefix`'s
/// participant.
fn advertised(ctx: &ros2_client::Context, of: &ros2_client::Context) -> Vec<std::net::IpAddr> {
    let prefix = of.domain_participant().guid().prefix;
    ctx.domain_participant()
        .discovered_writers()
        .into_iter()
        .filter(|w| w.writer_proxy.remote_writer_guid.prefix == prefix)
        .flat_map(|w| w.writer_proxy.unicast_locator_list.into_iter().map(|l| std::net::SocketAddr::from(l).ip()))
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn localhost_range_advertises_loopback_only_and_same_host_nodes_still_talk() {
    const DOMAIN: u16 = 106;
    let local = context_with(DOMAIN, &Discovery { range: DiscoveryRange::Localhost, peers: vec![] }).unwrap();
    let subnet = context_with(DOMAIN, &Discovery { range: DiscoveryRange::Subnet, peers: vec![] }).unwrap();
    let mut a = RosNode::new(&local, "/", "range_local").unwrap();
    let mut b = RosNode::new(&subnet, "/", "range_subnet").unwrap();
    let from_local = a.publisher::<PoseStamped>("/range_probe_local", &qos::stream()).unwrap();
    let from_subnet = b.publisher::<PoseStamped>("/range_probe_subnet", &qos::stream()).unwrap();
    let to_subnet = b.subscription::<PoseStamped>("/range_probe_local", &qos::stream()).unwrap();
    let to_local = a.subscription::<PoseStamped>("/range_probe_subnet", &qos::stream()).unwrap();
    let (mut s1, mut s2) = (Box::pin(to_subnet.async_stream()), Box::pin(to_local.async_stream()));
    // Each way, publish until a sample arrives (one sent before the match is lost).
    let (mut got1, mut got2) = (false, false);
    let mut resend = tokio::time::interval(Duration::from_millis(100));
    for _ in 0..150 {
        from_local.publish(PoseStamped::default()).unwrap();
        from_subnet.publish(PoseStamped::default()).unwrap();
        tokio::select! {
            Some(Ok(_)) = s1.next(), if !got1 => got1 = true,
            Some(Ok(_)) = s2.next(), if !got2 => got2 = true,
            _ = resend.tick() => {}
        }
        if got1 && got2 {
            break;
        }
    }
    assert!(got1 && got2, "same-host nodes did not talk both ways: local→subnet {got1}, subnet→local {got2}");
    let local_locs = advertised(&subnet, &local);
    assert!(!local_locs.is_empty(), "the LOCALHOST participant's writer was not discovered with its locators");
    assert!(local_locs.iter().all(|ip| ip.is_loopback()), "LOCALHOST advertised {local_locs:?}");
    // The control: without the range, this host's other interfaces are advertised (where it has any).
    let subnet_locs = advertised(&local, &subnet);
    let host_has_other_ipv4 = std::fs::read_to_string("/proc/net/fib_trie").is_ok_and(|t| {
        t.lines().zip(t.lines().skip(1)).any(|(ip, kind)| {
            kind.contains("32 host LOCAL")
                && ip.trim().trim_start_matches("|-- ").parse::<std::net::Ipv4Addr>().is_ok_and(|a| !a.is_loopback())
        })
    });
    if host_has_other_ipv4 {
        assert!(subnet_locs.iter().any(|ip| !ip.is_loopback()), "SUBNET advertised only {subnet_locs:?}");
    }
}
