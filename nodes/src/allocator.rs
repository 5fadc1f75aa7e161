//! `task_allocator`: runs layer 1 (prepare + allocate_start for the selected start) once and
//! publishes one latched RegionAssignment per region on `/swarm/region_assignments`
//! (reliable, transient-local, keep-last ℓ), then stays up so late joiners get them.

use crate::cli::RosArgs;
use crate::error::NodeError;
use crate::plan::Plan;
use crate::qos;
use crate::ros::{fuse_shutdown, NodeClock, RosNode};
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use coverage_msgs::rosgraph_msgs::Clock;
use futures::StreamExt;
use ros2_client::Context;
use std::future::Future;

pub const ASSIGNMENTS_TOPIC: &str = "/swarm/region_assignments";

#[derive(Clone, Debug, Default)]
pub struct AllocatorOptions {
    pub ros: RosArgs,
}

/// What the allocator published.
#[derive(Clone, Debug)]
pub struct AllocatorOutcome {
    pub assignments: Vec<RegionAssignment>,
}

/// Publishes the plan's assignments and waits for `shutdown`.
pub async fn run_task_allocator(
    ctx: &Context,
    plan: &Plan,
    opts: AllocatorOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<AllocatorOutcome, NodeError> {
    let mut shutdown = fuse_shutdown(shutdown);
    let (ns, name) = opts.ros.node_name("/", "task_allocator");
    let mut node = RosNode::new(ctx, &ns, &name)?;
    let l = plan.l();
    let publisher = node.publisher::<RegionAssignment>(ASSIGNMENTS_TOPIC, &qos::latched(l))?;
    let mut clock = NodeClock { use_sim_time: opts.ros.use_sim_time, latest_clock: None };
    let clock_sub = if clock.use_sim_time { Some(node.subscription::<Clock>("/clock", &qos::stream())?) } else { None };

    let (bases, a) = plan.allocate();
    let mut stopped = false;
    if let Some(sub) = &clock_sub {
        // use_sim_time: stamp the assignments with the first /clock sample.
        log::info!("use_sim_time: waiting for /clock before publishing the assignments");
        let mut st = Box::pin(sub.async_stream());
        loop {
            tokio::select! {
                _ = &mut shutdown => { stopped = true; break },
                Some(r) = st.next() => if let Ok((c, _)) = r { clock.latest_clock = Some(c.clock); break },
            }
        }
    }
    let msgs = plan.region_assignments(&bases, &a, clock.now());
    for m in &msgs {
        log::info!(
            "region {}/{}: robots {:?}, area {:.2} m², ε(M-ACO) = {:.4}",
            m.region_index,
            m.region_count,
            m.robot_ids,
            m.area_m2,
            m.maco_efficiency
        );
        publisher.publish(m.clone()).map_err(|e| NodeError::Run(format!("publishing the assignment: {e:?}")))?;
    }
    if !stopped {
        shutdown.await;
    }
    drop(clock_sub);
    drop(publisher);
    node.shutdown().await;
    Ok(AllocatorOutcome { assignments: msgs })
}
