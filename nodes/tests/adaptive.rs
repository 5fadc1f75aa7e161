//! Adaptive layer 1 over DDS: killing a controller in a real-time run re-allocates its region's
//! work within the documented time; restarting it brings the robot back into the allocation.

mod common;
use common::next_version;

use common::*;
use coverage_msgs::coverage_swarm_msgs::{DensityPatch, RegionAssignment};
use coverage_msgs::geometry_msgs::TwistStamped;
use coverage_nodes::qos;
use coverage_nodes::ros::{context, RosNode};
use coverage_nodes::sim::{Mode, SimOptions};
use coverage_nodes::topics;
use futures::StreamExt;
use std::time::{Duration, Instant};

fn region_of(set: &[RegionAssignment], robot: u32) -> Option<u32> {
    set.iter().find(|a| a.robot_ids.contains(&robot)).map(|a| a.region_index)
}

/// Waits until robot `id`'s patches come from region `region`.
async fn patches_from(ctx: &ros2_client::Context, id: usize, region: u32, deadline: Duration) {
    let mut node = RosNode::new(ctx, "/", &format!("test_patch_probe_{id}_{region}")).unwrap();
    let t = topics::density_patch(id);
    let sub = node.subscription::<DensityPatch>(&t, &topics::qos_of(&t, 1)).unwrap();
    {
        let mut st = Box::pin(sub.async_stream());
        let t0 = Instant::now();
        loop {
            let left = deadline.checked_sub(t0.elapsed()).expect("patches from the new region in time");
            let r = tokio::time::timeout(left, st.next()).await.expect("patches from the new region in time");
            if let Some(Ok((p, _))) = r {
                if p.region_index == region {
                    break;
                }
            }
        }
    }
    drop(sub);
    node.shutdown().await;
}

/// Waits until region `region`'s status reports the model integral `want`.
async fn status_with_model(ctx: &ros2_client::Context, region: u32, want: f64, deadline: Duration) {
    use coverage_msgs::coverage_swarm_msgs::RegionStatus;
    let mut node = RosNode::new(ctx, "/", &format!("test_status_probe_{region}")).unwrap();
    let t = topics::region_status(region as usize);
    let sub = node.subscription::<RegionStatus>(&t, &topics::qos_of(&t, 1)).unwrap();
    {
        let mut st = Box::pin(sub.async_stream());
        let t0 = Instant::now();
        let mut last = f64::NAN;
        loop {
            let left = deadline.checked_sub(t0.elapsed());
            let left = left.unwrap_or_else(|| panic!("region {region}: ∫φ̂ {want} never reported (last {last})"));
            let r = tokio::time::timeout(left, st.next()).await;
            let r = r.unwrap_or_else(|_| panic!("region {region}: ∫φ̂ {want} never reported (last {last})"));
            if let Some(Ok((s, _))) = r {
                last = s.model_integral;
                if (s.model_integral - want).abs() <= 1e-9 * want {
                    break;
                }
            }
        }
    }
    drop(sub);
    node.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_controller_is_reallocated_and_taken_back_when_restarted() {
    let (domain, l) = (140, 3);
    let mut cfg = config(600.0);
    cfg.simulation.record_interval_s = 0.1;
    let r = common::fast_reallocation(&mut cfg);
    let (lost_after, rejoin_after) = (r.lost_after_s, r.rejoin_after_s);
    let plan = plan(cfg, l, 0);
    let layer1 = plan.layer1();
    // The robot whose region has the fewest robots (its region is uncovered once it is gone).
    let victim =
        (0..layer1.robots()).min_by_key(|&i| (layer1.robots_of(layer1.region_of_robot[i]).len(), i)).unwrap() + 1;
    let ctx = context(domain).unwrap();
    let stop = Stop::new();
    let n = plan.selection.robots;
    let mut probe = RosNode::new(&ctx, "/", "test_adaptive_probe").unwrap();
    let sub = probe.subscription::<RegionAssignment>(topics::ASSIGNMENTS, &qos::latched(64)).unwrap();
    let mut st = Box::pin(sub.async_stream());
    let alloc = spawn_allocator(&ctx, &plan, &stop);
    let dens: Vec<_> = (1..=l).map(|j| spawn_density(&ctx, j, &stop)).collect();
    let victim_stop = Stop::new();
    let mut ctls = Vec::new();
    let mut victim_task = None;
    for i in 1..=n {
        if i == victim {
            victim_task = Some(spawn_controller(&ctx, i, Duration::from_millis(500), &victim_stop));
        } else {
            ctls.push(spawn_controller(&ctx, i, Duration::from_millis(500), &stop));
        }
    }
    let v1 = next_version(&mut st, 0, Duration::from_secs(30)).await;
    assert_eq!(v1[0].plan_version, 1);
    let sim_stop = Stop::new();
    let sim = {
        let (ctx, plan, sig) = (ctx.clone(), plan.clone(), sim_stop.signal());
        tokio::spawn(async move {
            run_sim(&ctx, &plan, SimOptions { mode: Mode::Realtime, progress: false, ..SimOptions::default() }, sig)
                .await
                .expect("sim")
        })
    };
    // The victim is running: its patches arrive from its first region, and it commands.
    patches_from(&ctx, victim, region_of(&v1, victim as u32).unwrap(), Duration::from_secs(60)).await;
    {
        let mut node = RosNode::new(&ctx, "/", "test_cmd_probe").unwrap();
        let t = topics::cmd_vel(victim);
        let sub = node.subscription::<TwistStamped>(&t, &topics::qos_of(&t, 1)).unwrap();
        {
            let mut cs = Box::pin(sub.async_stream());
            let got = tokio::time::timeout(Duration::from_secs(60), cs.next()).await;
            assert!(matches!(got, Ok(Some(Ok(_)))), "the victim commands within 60 s");
        }
        drop(sub);
        node.shutdown().await;
    }
    victim_stop.fire();
    let killed = victim_task.take().unwrap().await.unwrap();
    assert!(killed.commands > 0, "the victim flew before it was killed");
    let t_kill = Instant::now();
    let v2 = next_version(&mut st, 1, Duration::from_secs(30)).await;
    let took = t_kill.elapsed();
    // Documented: lost after `lost_after_s` of silence (its last status is at most one status
    // period old when it is killed), noticed within the allocator's 0.1 s check.
    assert!(took <= Duration::from_secs_f64(lost_after + 1.0), "re-allocated {took:?} after the kill");
    assert_eq!(v2[0].plan_version, 2);
    assert_eq!(region_of(&v2, victim as u32), None, "the victim is out");
    for i in (1..=n as u32).filter(|&i| i != victim as u32) {
        assert_eq!(v2.iter().filter(|a| a.robot_ids.contains(&i)).count(), 1, "robot {i} in one region");
    }
    // The density servers and controllers took version 2 without a restart: every robot's
    // patches come from its new region.
    for i in (1..=n).filter(|&i| i != victim) {
        patches_from(&ctx, i, region_of(&v2, i as u32).unwrap(), Duration::from_secs(20)).await;
    }
    // Restarted, the victim's controller hears version 2 without it, reports a heartbeat and
    // is taken back after the rejoin streak.
    let restarted_stop = Stop::new();
    let restarted = spawn_controller(&ctx, victim, Duration::from_millis(500), &restarted_stop);
    let t_back = Instant::now();
    let v3 = next_version(&mut st, 2, Duration::from_secs(30)).await;
    let took = t_back.elapsed();
    assert!(took >= Duration::from_secs_f64(rejoin_after), "taken back after {took:?}, before the rejoin streak");
    assert!(took <= Duration::from_secs_f64(rejoin_after + 5.0), "taken back after {took:?}");
    let back_region = region_of(&v3, victim as u32).expect("the victim is back");
    patches_from(&ctx, victim, back_region, Duration::from_secs(20)).await;
    sim_stop.fire();
    let sim = sim.await.unwrap();
    assert!(sim.steps > 0);
    stop.fire();
    restarted_stop.fire();
    restarted.await.unwrap();
    alloc.await.unwrap();
    for d in futures::future::join_all(dens).await {
        d.unwrap();
    }
    for c in futures::future::join_all(ctls).await {
        assert!(c.unwrap().region.is_some());
    }
    drop(st);
    drop(sub);
    probe.shutdown().await;
    drop(ctx);
}

/// A targets map from a RustDDS publisher replaces the targeted grids of a running allocator
/// (re-allocation off: a new map is always taken); a bad map changes nothing.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_targets_map_makes_a_new_version_over_the_new_grids_and_a_bad_map_changes_nothing() {
    use coverage_core::geom::GridCell;
    use coverage_msgs::builtin_interfaces::Time;
    use coverage_msgs::nav_msgs::OccupancyGrid;
    use coverage_nodes::allocator::{run_task_allocator, AllocatorOptions};
    use coverage_nodes::conv::{targets_map, vec2};
    let (domain, l) = (160, 3);
    let cfg = config(600.0);
    assert!(!cfg.adaptive.reallocation.enabled);
    let field = cfg.field();
    let plan = plan(cfg.clone(), l, 0);
    let ctx = context(domain).unwrap();
    let stop = Stop::new();
    let mut probe = RosNode::new(&ctx, "/", "test_targets_probe").unwrap();
    let sub = probe.subscription::<RegionAssignment>(topics::ASSIGNMENTS, &qos::latched(64)).unwrap();
    let mut st = Box::pin(sub.async_stream());
    let alloc = {
        let (ctx, plan, sig) = (ctx.clone(), plan.clone(), stop.signal());
        tokio::spawn(async move { run_task_allocator(&ctx, &plan, AllocatorOptions::default(), sig).await.unwrap() })
    };
    let dens: Vec<_> = (1..=l).map(|j| spawn_density(&ctx, j, &stop)).collect();
    let v1 = next_version(&mut st, 0, Duration::from_secs(30)).await;
    assert_eq!((v1[0].plan_version, v1[0].target_count), (1, 80));
    // The map's writer on its own participant (wait_for_subscription sees only readers its
    // own spinner discovered).
    let map_ctx = context(domain).unwrap();
    let mut node = RosNode::new(&map_ctx, "/", "test_targets_map").unwrap();
    let map_pub = node.publisher::<OccupancyGrid>(topics::TARGETS, &topics::qos_of(topics::TARGETS, 1)).unwrap();
    tokio::time::timeout(Duration::from_secs(60), map_pub.wait_for_subscription(&node.node))
        .await
        .expect("the allocator reads /swarm/targets");
    let uniform = cfg.targets("uniform").unwrap();
    // A bad map (wrong frame): no new version.
    let mut bad = targets_map(&field, &uniform, Time::ZERO);
    bad.header.frame_id = "map".into();
    map_pub.publish(bad).unwrap();
    let none = tokio::time::timeout(Duration::from_secs(3), next_version(&mut st, 1, Duration::from_secs(600))).await;
    assert!(none.is_err(), "a bad map made a new version");
    // A good map: the next version's regions hold exactly its grids.
    let good: Vec<GridCell> = uniform[10..].to_vec();
    map_pub.publish(targets_map(&field, &good, Time::ZERO)).unwrap();
    let v2 = next_version(&mut st, 1, Duration::from_secs(30)).await;
    assert_eq!((v2[0].plan_version, v2.len()), (2, l));
    assert_eq!(v2[0].target_count as usize, good.len());
    let mut got: Vec<GridCell> =
        v2.iter().flat_map(|a| a.grid_centres.iter().map(|p| field.cell_of(vec2(p)))).collect();
    got.sort_by_key(|g| (g.iy, g.ix));
    let mut want = good.clone();
    want.sort_by_key(|g| (g.iy, g.ix));
    assert_eq!(got, want, "the regions cover the new grids, each once");
    let n = plan.selection.robots as u32;
    for i in 1..=n {
        assert_eq!(v2.iter().filter(|a| a.robot_ids.contains(&i)).count(), 1, "robot {i} in one region");
    }
    stop.fire();
    let out = alloc.await.unwrap();
    assert_eq!((out.counters.maps, out.maps_dropped), (1, 1), "{:?}", out.counters);
    assert_eq!(out.assignments[0].plan_version, 2);
    for d in futures::future::join_all(dens).await {
        assert_eq!(d.unwrap().malformed, 0, "every density server took version 2");
    }
    drop(map_pub);
    node.shutdown().await;
    drop(st);
    drop(sub);
    probe.shutdown().await;
    drop(ctx);
}

/// A targets map sent to a running real-time swarm: the density servers and controllers take the
/// new version without a restart, and every robot's patches then come from its new region.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_targets_map_moves_a_running_swarm_to_its_new_regions() {
    use coverage_core::geom::GridCell;
    use coverage_msgs::builtin_interfaces::Time;
    use coverage_msgs::nav_msgs::OccupancyGrid;
    use coverage_nodes::assignment::density_model_of;
    use coverage_nodes::conv::targets_map;
    let (domain, l) = (161, 3);
    let mut cfg = config(600.0);
    cfg.simulation.record_interval_s = 0.1;
    let field = cfg.field();
    let plan = plan(cfg.clone(), l, 0);
    let ctx = context(domain).unwrap();
    let stop = Stop::new();
    let n = plan.selection.robots;
    let mut probe = RosNode::new(&ctx, "/", "test_targets_swarm_probe").unwrap();
    let sub = probe.subscription::<RegionAssignment>(topics::ASSIGNMENTS, &qos::latched(64)).unwrap();
    let mut st = Box::pin(sub.async_stream());
    let alloc = spawn_allocator(&ctx, &plan, &stop);
    let dens: Vec<_> = (1..=l).map(|j| spawn_density(&ctx, j, &stop)).collect();
    let ctls: Vec<_> = (1..=n).map(|i| spawn_controller(&ctx, i, Duration::from_millis(500), &stop)).collect();
    let v1 = next_version(&mut st, 0, Duration::from_secs(30)).await;
    let sim_stop = Stop::new();
    let sim = {
        let (ctx, plan, sig) = (ctx.clone(), plan.clone(), sim_stop.signal());
        tokio::spawn(async move {
            run_sim(&ctx, &plan, SimOptions { mode: Mode::Realtime, progress: false, ..SimOptions::default() }, sig)
                .await
                .expect("sim")
        })
    };
    patches_from(&ctx, 1, region_of(&v1, 1).unwrap(), Duration::from_secs(60)).await;
    let map_ctx = context(domain).unwrap();
    let mut node = RosNode::new(&map_ctx, "/", "test_targets_swarm_map").unwrap();
    let map_pub = node.publisher::<OccupancyGrid>(topics::TARGETS, &topics::qos_of(topics::TARGETS, 1)).unwrap();
    tokio::time::timeout(Duration::from_secs(60), map_pub.wait_for_subscription(&node.node))
        .await
        .expect("the allocator reads /swarm/targets");
    let new: Vec<GridCell> = cfg.targets("uniform").unwrap();
    map_pub.publish(targets_map(&field, &new, Time::ZERO)).unwrap();
    let v2 = next_version(&mut st, 1, Duration::from_secs(30)).await;
    assert_eq!((v2[0].plan_version, v2[0].target_count as usize), (2, new.len()));
    // Every density server serves its new region: its statuses carry the new model's ∫φ̂.
    for (old, new) in v1.iter().zip(&v2) {
        let want = density_model_of(new).model_integral;
        let before = density_model_of(old).model_integral;
        assert!((want - before).abs() > 1e-6 * want, "region {}: the new grids change ∫φ̂", new.region_index);
        status_with_model(&ctx, new.region_index, want, Duration::from_secs(20)).await;
    }
    // And every robot's patches come from its new region's server.
    for i in 1..=n {
        patches_from(&ctx, i, region_of(&v2, i as u32).unwrap(), Duration::from_secs(20)).await;
    }
    sim_stop.fire();
    assert!(sim.await.unwrap().steps > 0);
    stop.fire();
    alloc.await.unwrap();
    for d in futures::future::join_all(dens).await {
        assert_eq!(d.unwrap().malformed, 0, "every density server took version 2");
    }
    for c in futures::future::join_all(ctls).await {
        assert!(c.unwrap().region.is_some());
    }
    drop(map_pub);
    node.shutdown().await;
    drop(st);
    drop(sub);
    probe.shutdown().await;
    drop(ctx);
}
