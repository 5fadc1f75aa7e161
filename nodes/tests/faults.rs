//! Fault injection over DDS: a single hostile sample must not stop, slow or steer the swarm.

mod common;

use common::*;
use coverage_core::experiment::build_world;
use coverage_core::geom::v2;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::geometry_msgs::{PoseArray, TwistStamped};
use coverage_nodes::conv::{pose_array, twist_stamped};
use coverage_nodes::ros::{context, RosNode};
use coverage_nodes::sim::{Mode, SimOptions};
use coverage_nodes::topics;
use futures::StreamExt;
use std::time::Duration;

/// Every robot at every step within 1e-9 m of the headless run of the same plan.
fn assert_headless_trajectory(
    cfg: &coverage_core::config::Config,
    plan: &coverage_nodes::plan::Plan,
    trajectory: &[Vec<coverage_core::geom::Vec2>],
) {
    let (bases, a) = plan.allocate();
    let mut w = build_world(cfg, &plan.prepared, plan.l(), &bases, &a);
    for (k, dds) in trajectory.iter().enumerate() {
        for (i, (p, q)) in dds.iter().zip(w.positions()).enumerate() {
            assert!((p - q).norm() <= 1e-9, "robot {} at step {k}: {p:?} vs headless {q:?}", i + 1);
        }
        w.step();
    }
}

/// Property: `/swarm/poses` samples stamped 5000 steps ahead and ~1e9 s ahead and a
/// `/robot_1/cmd_vel` stamped a million steps ahead, sent in the middle of a lockstep run,
/// change nothing — no command or status timeout, the trajectory is still the headless one — and
/// each is counted as refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn samples_stamped_far_ahead_change_nothing() {
    let (domain, l, duration) = (63, 3, 12.0);
    let cfg = config(duration);
    let plan = plan(cfg.clone(), l, 0);
    let clock = plan.selection.clock;
    let n = plan.selection.robots;
    let bases = plan.allocate().0;
    let run = run_system(
        domain,
        plan.clone(),
        // The command stamped ahead must reach the step check (not the writer check, which comes
        // first and refuses this node's commands: commands_from_another_node_steer_nothing).
        SimOptions { keep_trajectory: true, cmd_from_controller_only: false, ..SimOptions::default() },
        Duration::from_secs(60),
        |_| {
            let bases = bases.clone();
            async move {
                // Its own participant, as another process on the domain would be.
                tokio::spawn(async move {
                    let ctx = context(domain).unwrap();
                    let mut node = RosNode::new(&ctx, "/", "test_far_ahead").unwrap();
                    let q = topics::qos_of(topics::POSES, 1);
                    let poses_pub = node.publisher::<PoseArray>(topics::POSES, &q).unwrap();
                    let cmd_pub = node.publisher::<TwistStamped>(&topics::cmd_vel(1), &q).unwrap();
                    let poses_sub = node.subscription::<PoseArray>(topics::POSES, &q).unwrap();
                    cmd_pub.wait_for_subscription(&node.node).await;
                    // Every density server's reader: ros2-client has no event for a count of
                    // matches, so the count is polled.
                    let t0 = std::time::Instant::now();
                    while poses_pub.get_subscription_count(&node.node) < l {
                        assert!(t0.elapsed() < Duration::from_secs(30), "{l} /swarm/poses readers within 30 s");
                        tokio::time::sleep(Duration::from_millis(20)).await;
                    }
                    // In the middle of the run: at each of 50 steps from step 100 on, as the sim
                    // publishes them (a reader whose side of discovery lags drops a new writer's
                    // samples until it has matched it, so they go out many times).
                    let mut st = Box::pin(poses_sub.async_stream());
                    let mut sent = 0;
                    while sent < 50 {
                        let Some(Ok((p, _))) = st.next().await else { panic!("the poses stream ended") };
                        let Some(k) = clock.step(&p.header.stamp).filter(|&k| k >= 100) else { continue };
                        poses_pub.publish(pose_array(&bases, clock.stamp(k + 5000))).unwrap();
                        poses_pub.publish(pose_array(&bases, Time::new(1_000_000_000, 0))).unwrap();
                        cmd_pub.publish(twist_stamped(v2(1.0, 1.0), clock.stamp(k + 1_000_000))).unwrap();
                        sent += 1;
                    }
                    drop(st);
                    drop((poses_pub, cmd_pub, poses_sub));
                    node.shutdown().await;
                    drop(ctx);
                });
            }
        },
    )
    .await;
    let sim = &run.sim;
    assert!(sim.completed);
    assert_eq!(sim.steps, (duration / cfg.simulation.dt_s).round() as u64);
    assert_eq!((sim.cmd_timeouts, sim.status_timeouts), (0, 0), "nobody stalled");
    assert!(sim.future_cmds >= 1, "the commands stamped ahead were refused: {}", sim.future_cmds);
    for (j, d) in run.densities.iter().enumerate() {
        assert!(d.out_of_window >= 1, "region {}: the far samples were dropped: {d:?}", j + 1);
        assert_eq!(d.caught_up, 0, "region {}: no catch-up work", j + 1);
    }
    assert_headless_trajectory(&cfg, &plan, &sim.trajectory);
    assert_eq!(sim.trajectory[0].len(), n);
}

/// Property: swarm_sim restarted alone (a second run after the first has ended, the other nodes
/// still running) is followed by the density servers and controllers: the second run completes
/// without a command or status timeout, and its record equals the first one's (both equal the
/// headless run), solver counts included.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_sim_is_followed_by_the_running_nodes() {
    let (domain, l, duration) = (68, 3, 1.0);
    let cfg = config(duration);
    let plan = plan(cfg.clone(), l, 0);
    let n = plan.selection.robots;
    let ctx = context(domain).unwrap();
    let stop = Stop::new();
    let alloc = spawn_allocator(&ctx, &plan, &stop);
    let dens: Vec<_> = (1..=l).map(|j| spawn_density(&ctx, j, &stop)).collect();
    let ctls: Vec<_> = (1..=n).map(|i| spawn_controller(&ctx, i, Duration::from_secs(60), &stop)).collect();
    let opts = SimOptions { keep_trajectory: true, ..SimOptions::default() };
    // Each run in a participant of its own, as a restarted swarm_sim process would be.
    let sim_ctx = context(domain).unwrap();
    let first = run_sim(&sim_ctx, &plan, opts.clone(), Stop::new().signal()).await.expect("first run");
    drop(sim_ctx);
    let sim_ctx = context(domain).unwrap();
    let second = run_sim(&sim_ctx, &plan, opts, Stop::new().signal()).await.expect("second run");
    drop(sim_ctx);
    stop.fire();
    alloc.await.unwrap();
    let densities: Vec<_> = futures::future::join_all(dens).await.into_iter().map(Result::unwrap).collect();
    let controllers: Vec<_> = futures::future::join_all(ctls).await.into_iter().map(Result::unwrap).collect();
    drop(ctx);
    assert!(first.completed && second.completed);
    assert_eq!((second.cmd_timeouts, second.status_timeouts), (0, 0));
    for d in &densities {
        assert_eq!(d.resyncs, 1, "{d:?}");
    }
    for c in &controllers {
        assert_eq!(c.resyncs, 1, "{c:?}");
    }
    let mut a = first.record.clone();
    a.wall_time_s = second.record.wall_time_s;
    assert_eq!(a, second.record, "the second run equals the first");
    assert_headless_trajectory(&cfg, &plan, &second.trajectory);
}

/// Property: a participant that is not robot 1's controller (node `/rogue_driver`) answering every
/// step of `/robot_1/cmd_vel` at once with full speed toward robot 2 steers nothing: the lockstep
/// run is still the headless one, and its commands are counted as foreign.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn commands_from_another_node_steer_nothing() {
    let (domain, l, duration) = (102, 3, 6.0);
    let cfg = config(duration);
    let plan = plan(cfg.clone(), l, 0);
    let clock = plan.selection.clock;
    let umax = cfg.control.cbf.max_speed_mps;
    let run = run_system(
        domain,
        plan.clone(),
        SimOptions { keep_trajectory: true, ..SimOptions::default() },
        Duration::from_secs(60),
        |_| async move {
            tokio::spawn(async move {
                let ctx = context(domain).unwrap();
                let mut node = RosNode::new(&ctx, "/", "rogue_driver").unwrap();
                let q = topics::qos_of(topics::POSES, 1);
                let cmd_pub = node.publisher::<TwistStamped>(&topics::cmd_vel(1), &q).unwrap();
                let poses_sub = node.subscription::<PoseArray>(topics::POSES, &q).unwrap();
                let mut st = Box::pin(poses_sub.async_stream());
                let mut sent = 0;
                while sent < 200 {
                    let Some(Ok((p, _))) = st.next().await else { break };
                    let Some(k) = clock.step(&p.header.stamp) else { continue };
                    let (a, b) = (&p.poses[0].position, &p.poses[1].position);
                    let u = v2(umax * (b.x - a.x).signum(), umax * (b.y - a.y).signum());
                    let _ = cmd_pub.publish(twist_stamped(u, clock.stamp(k)));
                    sent += 1;
                }
                drop(st);
                drop((cmd_pub, poses_sub));
                node.shutdown().await;
                drop(ctx);
            });
        },
    )
    .await;
    let sim = &run.sim;
    assert!(sim.completed);
    assert_eq!((sim.cmd_timeouts, sim.status_timeouts), (0, 0));
    assert!(sim.foreign_cmds >= 1, "the rogue's commands were seen and refused: {}", sim.foreign_cmds);
    assert_headless_trajectory(&cfg, &plan, &sim.trajectory);
}

/// Property (stale → stop, real time): when region 1's density server stops in the middle of a
/// 50 Hz run, its robots' controllers go stale (no patch for `stale_after` = 300 ms = 15 steps)
/// and command zero, and each of those robots is at zero velocity within the staleness limit plus
/// a few steps (the stale check runs four times per limit; one step of delivery) — not after
/// swarm_sim's own 2 s command timeout; the other robots keep moving.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_whose_inputs_go_stale_stops_within_the_limit() {
    let (domain, l, duration, k_stop) = (103, 3, 8.0, 150u64);
    let stale_after = Duration::from_millis(300);
    let cfg = config(duration);
    let plan = plan(cfg.clone(), l, 0);
    let (n, dt, clock) = (plan.selection.robots, cfg.simulation.dt_s, plan.selection.clock);
    let region_of = plan.allocate().1.maco.region_of_robot;
    let ctx = context(domain).unwrap();
    let (stop, stop_region_1) = (Stop::new(), Stop::new());
    let alloc = spawn_allocator(&ctx, &plan, &stop);
    let dens: Vec<_> = (1..=l).map(|j| spawn_density(&ctx, j, if j == 1 { &stop_region_1 } else { &stop })).collect();
    let ctls: Vec<_> = (1..=n).map(|i| spawn_controller(&ctx, i, stale_after, &stop)).collect();
    // Stops region 1's server as the sim publishes step k_stop.
    let killer = {
        let ctx = context(domain).unwrap();
        tokio::spawn(async move {
            let mut node = RosNode::new(&ctx, "/", "test_stopper").unwrap();
            let sub = node.subscription::<PoseArray>(topics::POSES, &topics::qos_of(topics::POSES, 1)).unwrap();
            let mut st = Box::pin(sub.async_stream());
            while let Some(r) = st.next().await {
                if r.ok().and_then(|(p, _)| clock.step(&p.header.stamp)).is_some_and(|k| k >= k_stop) {
                    break;
                }
            }
            stop_region_1.fire();
            drop(st);
            drop(sub);
            node.shutdown().await;
        })
    };
    let opts = SimOptions { mode: Mode::Realtime, keep_trajectory: true, ..SimOptions::default() };
    let sim = run_sim(&ctx, &plan, opts, Stop::new().signal()).await.expect("sim");
    killer.await.unwrap();
    stop.fire();
    alloc.await.unwrap();
    for d in futures::future::join_all(dens).await {
        d.unwrap();
    }
    let controllers: Vec<_> = futures::future::join_all(ctls).await.into_iter().map(Result::unwrap).collect();
    drop(ctx);
    assert!(sim.completed);
    let t = &sim.trajectory;
    let limit_steps = (stale_after.as_secs_f64() / dt).ceil() as u64;
    let bound = k_stop + limit_steps + limit_steps / 4 + 2;
    let moved = |i: usize, a: u64, b: u64| (t[b as usize][i] - t[a as usize][i]).norm() > 1e-12;
    let last = t.len() as u64 - 1;
    for i in 0..n {
        if region_of[i] == 0 {
            assert!(moved(i, k_stop - 20, k_stop), "robot {} was moving before its server stopped", i + 1);
            let still_from = (k_stop..last).rev().find(|&k| moved(i, k, k + 1)).map_or(k_stop, |k| k + 1);
            assert!(
                still_from <= bound,
                "robot {}: still from step {still_from}, expected by step {bound} (server stopped at {k_stop}, \
                 staleness limit {limit_steps} steps)",
                i + 1
            );
            assert!(controllers[i].stale_events >= 1, "robot {}: {:?}", i + 1, controllers[i]);
        } else {
            assert!(moved(i, bound, last), "robot {} (another region) kept working", i + 1);
        }
    }
    assert!(sim.holds >= 1, "the zero commands were taken as holds: {}", sim.holds);
}

/// Property: `/swarm/poses` samples of 17.9 MB (320 000 poses, above the nodes' sample size
/// limit) sent mid-run are dropped by the DDS layer before anything is allocated or decoded: no
/// density server decodes one (none counted as malformed), each is counted as refused, and the
/// lockstep run is unchanged (no timeout, the headless trajectory).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_samples_are_dropped_before_decoding() {
    use coverage_msgs::geometry_msgs::Pose;
    let (domain, l, duration) = (104, 3, 6.0);
    let cfg = config(duration);
    let plan = plan(cfg.clone(), l, 0);
    let clock = plan.selection.clock;
    let refused_before = ros2_client::dds::rustdds::refused_fragmented_samples();
    let run = run_system(
        domain,
        plan.clone(),
        SimOptions { keep_trajectory: true, ..SimOptions::default() },
        Duration::from_secs(60),
        |_| async move {
            tokio::spawn(async move {
                let ctx = context(domain).unwrap();
                let mut node = RosNode::new(&ctx, "/", "test_oversized").unwrap();
                let q = topics::qos_of(topics::POSES, 1);
                let poses_pub = node.publisher::<PoseArray>(topics::POSES, &q).unwrap();
                let poses_sub = node.subscription::<PoseArray>(topics::POSES, &q).unwrap();
                let mut st = Box::pin(poses_sub.async_stream());
                let mut sent = 0;
                while sent < 3 {
                    let Some(Ok((p, _))) = st.next().await else { break };
                    let Some(k) = clock.step(&p.header.stamp).filter(|&k| k >= 50 && k % 40 == 10) else { continue };
                    let mut big = p.clone();
                    big.poses = vec![Pose::default(); 320_000];
                    big.header.stamp = clock.stamp(k);
                    let _ = poses_pub.publish(big);
                    sent += 1;
                }
                drop(st);
                drop((poses_pub, poses_sub));
                node.shutdown().await;
                drop(ctx);
            });
        },
    )
    .await;
    let sim = &run.sim;
    assert!(sim.completed);
    assert_eq!((sim.cmd_timeouts, sim.status_timeouts), (0, 0));
    let refused = ros2_client::dds::rustdds::refused_fragmented_samples() - refused_before;
    assert!(refused >= l, "every density server's reader refused them: {refused}");
    for (j, d) in run.densities.iter().enumerate() {
        assert_eq!(d.malformed, 0, "region {}: nothing oversized was decoded: {d:?}", j + 1);
    }
    assert_headless_trajectory(&cfg, &plan, &sim.trajectory);
}
