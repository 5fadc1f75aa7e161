//! Late joiners, stale inputs and malformed messages: the nodes drop or survive them and the run completes.

mod common;

use common::*;
use coverage_core::density::DensityState;
use coverage_core::experiment::build_world;
use coverage_core::geom::v2;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment};
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
use coverage_nodes::controller::{ControllerOptions, PoseSource};
use coverage_nodes::conv::{patch_msg, point, pose_array, pose_stamped, twist_stamped, velocity};
use coverage_nodes::qos;
use coverage_nodes::ros::{context, RosNode};
use coverage_nodes::sim::SimOptions;
use coverage_nodes::topics::{
    cmd_vel as cmd_topic, controller_status as controller_status_topic, density_patch as patch_topic,
    pose as pose_topic, POSES as POSES_TOPIC,
};
use futures::StreamExt;
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_controller_gets_its_assignment_including_late_joiners() {
    let (l, duration) = (2, 0.5);
    let plan = plan(config(duration), l, 1);
    let (n, ctx) = (plan.selection.robots, context(62).unwrap());
    let stop = Stop::new();
    // Robots 1–3 start before the allocator, 4–6 only after it has published (transient local).
    let mut ctls: Vec<_> = (1..=3).map(|i| spawn_controller(&ctx, i, Duration::from_secs(60), &stop)).collect();
    let alloc = spawn_allocator(&ctx, &plan, &stop);
    let published = wait_for_assignments(&ctx, l).await;
    assert_eq!(published.iter().map(|a| a.region_index).collect::<Vec<_>>(), vec![1, 2]);
    ctls.extend((4..=n).map(|i| spawn_controller(&ctx, i, Duration::from_secs(60), &stop)));
    let dens: Vec<_> = (1..=l).map(|j| spawn_density(&ctx, j, &stop)).collect();
    // The run completes only if every controller answered every step, i.e. had its task.
    let sim = common::run_sim(&ctx, &plan, SimOptions::default(), Stop::new().signal()).await.unwrap();
    assert!(sim.completed);
    assert_eq!(sim.cmd_timeouts, 0);
    stop.fire();
    alloc.await.unwrap();
    let ctl: Vec<_> = futures::future::join_all(ctls).await.into_iter().map(Result::unwrap).collect();
    for d in futures::future::join_all(dens).await {
        assert!(d.unwrap().steps > 0);
    }
    let (_, a) = plan.allocate();
    for (i, c) in ctl.iter().enumerate() {
        let expect = a.maco.region_of_robot[i] as u32 + 1;
        assert_eq!(c.region, Some(expect), "robot {}", i + 1);
        let listed = published.iter().find(|r| r.region_index == expect).unwrap();
        assert!(listed.robot_ids.contains(&(i as u32 + 1)), "1-based robot ids: {:?}", listed.robot_ids);
        assert!(c.commands > 0);
    }
    drop(ctx);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn controller_whose_pose_stream_stops_commands_zero_once() {
    // One after the other (not as two tests running at once): the discovery of two such set-ups
    // in parallel on a loaded machine can lag by more than the staleness limit.
    inputs_stop(63, PoseSource::Patch).await;
    inputs_stop(66, PoseSource::Swarm).await;
    inputs_stop(68, PoseSource::Topic).await;
}

/// Robot 1's controller (own pose from `source`) gets three steps of input, then nothing.
async fn inputs_stop(domain: u16, source: PoseSource) {
    let cfg = config(1.0);
    let plan = plan(cfg.clone(), 3, 0);
    let ctx = context(domain).unwrap();
    let stop = Stop::new();
    let stale = Duration::from_millis(300);
    let opts = ControllerOptions { pose_source: source, ..ControllerOptions::new(1, stale) };
    let ctl = spawn_controller_with(&ctx, opts, &stop);

    // The test plays allocator, density server and simulator for robot 1.
    let (bases, a) = plan.allocate();
    let assignments = plan.region_assignments(Default::default());
    // Its own participant (see the malformed-message test on wait_for_subscription).
    let feeder_ctx = context(domain).unwrap();
    let mut node = RosNode::new(&feeder_ctx, "/", "test_feeder").unwrap();
    let q = qos::stream();
    let apub = node.publisher::<RegionAssignment>(coverage_nodes::topics::ASSIGNMENTS, &qos::latched(3)).unwrap();
    let pose_pub = node.publisher::<PoseStamped>(&pose_topic(1), &q).unwrap();
    let all_pub = node.publisher::<PoseArray>(POSES_TOPIC, &q).unwrap();
    let patch_pub = node.publisher::<DensityPatch>(&patch_topic(1), &q).unwrap();
    let cmd_sub = node.subscription::<TwistStamped>(&cmd_topic(1), &q).unwrap();
    let status_sub = node.subscription::<ControllerStatus>(&controller_status_topic(1), &q).unwrap();
    for m in assignments {
        apub.publish(m).unwrap();
    }
    let j = a.maco.region_of_robot[0];
    let model = plan.prepared.partitions[&3].models[j].clone();
    let state = DensityState::new(model.clone());
    let w = build_world(&cfg, &plan.prepared, 3, &bases, &a);
    let clock = plan.selection.clock;
    let mut cmds = Box::pin(cmd_sub.async_stream());
    let mut statuses = Box::pin(status_sub.async_stream());
    if source == PoseSource::Topic {
        pose_pub.wait_for_subscription(&node.node).await;
    }
    patch_pub.wait_for_subscription(&node.node).await;
    if source != PoseSource::Patch {
        all_pub.wait_for_subscription(&node.node).await;
    }
    let radius = plan.prepared.radii[0];
    for k in 0..3u64 {
        let stamp = clock.stamp(k);
        let patch = state.patch(bases[0], radius);
        let t0 = std::time::Instant::now();
        // Re-sent until answered (the controller's side of the match may lag behind ours).
        let c = loop {
            if source == PoseSource::Topic {
                pose_pub.publish(pose_stamped(bases[0], stamp)).unwrap();
            }
            let mut m = patch_msg(&patch, &model.geom, k, stamp, 0, j);
            if source == PoseSource::Patch {
                m.robot_positions = w.positions().iter().map(|p| point(*p)).collect();
            }
            patch_pub.publish(m).unwrap();
            all_pub.publish(pose_array(w.positions(), stamp)).unwrap();
            match tokio::time::timeout(Duration::from_millis(250), cmds.next()).await {
                Ok(Some(Ok((c, _)))) if c.header.stamp == stamp => break c,
                _ => assert!(t0.elapsed() < Duration::from_secs(10), "no command for step {k} within 10 s"),
            }
        };
        assert!(velocity(&c).norm() > 0.0, "robot 1 starts outside its region and moves");
    }
    // Inputs stop: one zero command (skipping answers to re-sent step 2), then silence.
    let c = loop {
        let (c, _) =
            tokio::time::timeout(Duration::from_secs(5), cmds.next()).await.expect("zero command").unwrap().unwrap();
        if velocity(&c) == v2(0.0, 0.0) {
            break c;
        }
    };
    assert_eq!(c.header.stamp, clock.stamp(2));
    let stale_status = loop {
        let (s, _) =
            tokio::time::timeout(Duration::from_secs(5), statuses.next()).await.expect("status").unwrap().unwrap();
        if s.stale_events > 0 {
            break s;
        }
    };
    assert_eq!(stale_status.stale_events, 1);
    assert!(stale_status.input_age_s >= stale.as_secs_f64(), "{}", stale_status.input_age_s);
    assert!(tokio::time::timeout(3 * stale, cmds.next()).await.is_err(), "only one zero command");
    stop.fire();
    let out = ctl.await.unwrap();
    assert_eq!(out.stale_events, 1);
    assert_eq!(out.commands, 3);
    drop((cmds, statuses));
    drop((apub, pose_pub, all_pub, patch_pub, cmd_sub, status_sub));
    node.shutdown().await;
    drop(feeder_ctx);
    drop(ctx);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_messages_are_dropped_and_the_system_keeps_stepping() {
    let (l, duration) = (3, 2.0);
    let cfg = config(duration);
    let plan = plan(cfg.clone(), l, 2);
    let clock = plan.selection.clock;
    let (n, plan_l) = (plan.selection.robots, plan.l());
    let region_1 = plan.allocate().1.maco.region_of_robot[0] as u32 + 1;
    let run = run_system(
        64,
        plan.clone(),
        SimOptions { keep_trajectory: true, ..SimOptions::default() },
        Duration::from_secs(60),
        |_| async move {
            // Its own participant: wait_for_subscription only sees readers discovered by this
            // node's spinner, and readers of the shared participant created before it never are.
            let ctx = context(64).unwrap();
            let mut node = RosNode::new(&ctx, "/", "test_vandal").unwrap();
            let q = qos::stream();
            let poses_pub = node.publisher::<PoseArray>(POSES_TOPIC, &q).unwrap();
            let patch_pub = node.publisher::<DensityPatch>(&patch_topic(1), &q).unwrap();
            patch_pub.wait_for_subscription(&node.node).await;
            // The density servers read the arrays (the controllers take the positions from their
            // patches): wait until all have matched.
            let readers = plan_l;
            let t0 = std::time::Instant::now();
            while poses_pub.get_subscription_count(&node.node) < readers {
                assert!(t0.elapsed() < Duration::from_secs(30), "{readers} /swarm/poses readers within 30 s");
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            // A reader drops samples of a writer it has not matched yet (its side of discovery may
            // lag), so the bad samples are sent a few times.
            for _ in 0..10 {
                // A pose array with a NaN and a patch whose values do not fill width × height, for step 1.
                let mut nan = pose_array(&vec![v2(1.0, 1.0); n], clock.stamp(1));
                nan.poses[0].position.x = f64::NAN;
                poses_pub.publish(nan).unwrap();
                let mut bad = DensityPatch {
                    step: 1,
                    robot_id: 1,
                    region_index: 1,
                    resolution_m: 0.1,
                    raster_nx: 10,
                    raster_ny: 10,
                    width: 3,
                    height: 3,
                    values: vec![0.5; 4],
                    ..Default::default()
                };
                bad.header.stamp = clock.stamp(1);
                patch_pub.publish(bad.clone()).unwrap();
                // A well-formed patch for robot 1 with one robot position instead of n.
                bad.region_index = region_1;
                bad.values = vec![0.5; 9];
                bad.robot_positions = vec![point(v2(1.0, 1.0))];
                patch_pub.publish(bad).unwrap();
                // Also a pose array whose stamp is not a step, and one of the wrong length.
                poses_pub.publish(pose_array(&vec![v2(1.0, 1.0); n], Time::new(0, 7))).unwrap();
                poses_pub.publish(pose_array(&[v2(1.0, 1.0)], clock.stamp(1))).unwrap();
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            // Keep the writers a moment for repairs of the last burst: ros2-client's Publisher does
            // not expose RustDDS's wait_for_acknowledgments, the event this stands in for. The
            // assertions below do not depend on it (any one burst suffices), only its margin does.
            tokio::time::sleep(Duration::from_millis(200)).await;
            drop((poses_pub, patch_pub));
            node.shutdown().await;
            drop(ctx);
        },
    )
    .await;
    assert!(run.sim.completed);
    assert_eq!(run.sim.steps, (duration / cfg.simulation.dt_s).round() as u64);
    // Every density server read and dropped the three kinds of bad arrays; robot 1's controller
    // both bad patches.
    for d in &run.densities {
        assert!(d.malformed >= 3, "{d:?}");
    }
    assert!(run.controllers[0].malformed_patch >= 2, "{:?}", run.controllers[0]);
    assert_eq!(run.sim.cmd_timeouts, 0);
    // Nothing else changed: the trajectory is still the headless one.
    let (bases, a) = plan.allocate();
    let mut w = build_world(&cfg, &plan.prepared, l, &bases, &a);
    for dds in &run.sim.trajectory {
        for (p, q) in dds.iter().zip(w.positions()) {
            assert!((p - q).norm() <= 1e-9);
        }
        w.step();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nan_and_oversized_commands_are_dropped_or_clamped_by_the_sim() {
    // The sim and the allocator alone: the test answers for every robot and region.
    let cfg = config(0.1);
    let plan = plan(cfg.clone(), 1, 0);
    let n = plan.selection.robots;
    let ctx = context(65).unwrap();
    let stop = Stop::new();
    let alloc = spawn_allocator(&ctx, &plan, &stop);
    let clock = plan.selection.clock;
    let feeder = {
        let ctx = ctx.clone();
        tokio::spawn(async move {
            let mut node = RosNode::new(&ctx, "/", "test_answers").unwrap();
            let q = qos::stream();
            let cmd_pubs: Vec<_> =
                (1..=n).map(|i| node.publisher::<TwistStamped>(&cmd_topic(i), &q).unwrap()).collect();
            let status_pub =
                node.publisher::<coverage_msgs::coverage_swarm_msgs::RegionStatus>("/region_1/status", &q).unwrap();
            let poses = node.subscription::<PoseArray>(POSES_TOPIC, &q).unwrap();
            let mut st = Box::pin(poses.async_stream());
            // Answer every pose array, re-sent ones too: the sim re-sends step 0 until every robot
            // has answered once, and a command published before its reader matched is lost.
            while let Ok(Some(Ok((p, _)))) = tokio::time::timeout(Duration::from_secs(5), st.next()).await {
                let k = clock.step(&p.header.stamp).unwrap();
                for (i, publ) in cmd_pubs.iter().enumerate() {
                    let u = match (i, k) {
                        (0, 1) => v2(f64::NAN, 0.0),
                        (1, _) => v2(5.0, -5.0),
                        _ => v2(0.1, 0.0),
                    };
                    publ.publish(twist_stamped(u, p.header.stamp)).unwrap();
                }
                let mut s = coverage_msgs::coverage_swarm_msgs::RegionStatus {
                    step: k,
                    region_index: 1,
                    density_integral: 1.0,
                    model_integral: 2.0,
                    ..Default::default()
                };
                s.header.stamp = p.header.stamp;
                status_pub.publish(s).unwrap();
            }
            drop(st);
            drop((cmd_pubs, status_pub, poses));
            node.shutdown().await;
        })
    };
    let sim = common::run_sim(
        &ctx,
        &plan,
        // The test plays the controllers: the sim takes commands from any writer.
        SimOptions { keep_trajectory: true, cmd_from_controller_only: false, ..SimOptions::default() },
        Stop::new().signal(),
    )
    .await
    .unwrap();
    assert!(sim.completed);
    assert_eq!(sim.nonfinite_cmds, 1);
    // Robot 2 commands ±5 m/s at every step (and at every re-send of step 0): each is clamped.
    assert!(sim.clamped > sim.steps, "clamped {} of {} steps", sim.clamped, sim.steps);
    let (bases, _) = plan.allocate();
    let umax = cfg.control.cbf.max_speed_mps;
    let dt = cfg.simulation.dt_s;
    // Robot 1 stood still during step 1 (NaN → zero); robot 2 moved at the clamped ±u_max.
    let t = &sim.trajectory;
    assert_eq!(t[2][0], t[1][0]);
    assert!((t[1][0].x - bases[0].x - 0.1 * dt).abs() < 1e-12);
    assert!((t[1][1] - bases[1] - v2(umax * dt, -umax * dt)).norm() < 1e-12);
    assert_eq!(sim.record.samples.zeta[0], 0.5);
    feeder.abort();
    let _ = feeder.await;
    stop.fire();
    alloc.await.unwrap();
    drop(ctx);
}

/// `--sync latest`: robot 1's controller answers each new pose at once with the newest patch it
/// holds (not waiting for the patch of the pose's step), exactly as the core computes it from
/// those inputs; once the newest patch is older than the staleness limit it commands zero once
/// and answers no further pose with that patch.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn latest_sync_answers_each_pose_with_the_newest_patch() {
    use coverage_core::coverage::{control, ControlInputs};
    use coverage_core::density::RegionRaster;
    use coverage_nodes::assignment::task_of as task_from_assignment;
    use coverage_nodes::controller::{run_coverage_controller, SyncPolicy};
    use coverage_nodes::conv::{patch_from_msg, StepClock};
    use coverage_nodes::error::NodeError;
    use ros2_client::Publisher;

    let domain = 100;
    let cfg = config(1.0);
    let plan = plan(cfg.clone(), 3, 0);
    let ctx = context(domain).unwrap();
    let stale = Duration::from_millis(1500);
    // A status every step: its `mass` (∫φ over the robot's sensing set) says which patch was used.
    let latest = ControllerOptions {
        sync: SyncPolicy::Latest,
        pose_source: PoseSource::Swarm,
        status_every: 1,
        ..ControllerOptions::new(1, stale)
    };

    // The patch carries no answer to wait for in this mode: positions from the patch are refused.
    let bad = ControllerOptions { pose_source: PoseSource::Patch, ..latest.clone() };
    match run_coverage_controller(&ctx, bad, std::future::pending()).await {
        Err(NodeError::Usage(m)) => assert!(m.contains("--pose-source"), "{m}"),
        other => panic!("expected a usage error, got {other:?}"),
    }

    let stop = Stop::new();
    let ctl = spawn_controller_with(&ctx, latest, &stop);
    let (bases, a) = plan.allocate();
    let assignments = plan.region_assignments(Default::default());
    let feeder_ctx = context(domain).unwrap();
    let mut node = RosNode::new(&feeder_ctx, "/", "test_latest_feeder").unwrap();
    let q = qos::stream();
    let apub = node.publisher::<RegionAssignment>(coverage_nodes::topics::ASSIGNMENTS, &qos::latched(3)).unwrap();
    let all_pub = node.publisher::<PoseArray>(POSES_TOPIC, &q).unwrap();
    let patch_pub = node.publisher::<DensityPatch>(&patch_topic(1), &q).unwrap();
    let cmd_sub = node.subscription::<TwistStamped>(&cmd_topic(1), &q).unwrap();
    let status_sub = node.subscription::<ControllerStatus>(&controller_status_topic(1), &q).unwrap();
    let j = a.maco.region_of_robot[0];
    let mine = assignments.iter().find(|m| m.region_index as usize == j + 1).unwrap().clone();
    for m in assignments {
        apub.publish(m).unwrap();
    }
    let model = plan.prepared.partitions[&3].models[j].clone();
    let mut state = DensityState::new(model.clone());
    let clock = plan.selection.clock;
    let radius = plan.prepared.radii[0];
    let mut cmds = Box::pin(cmd_sub.async_stream());
    let mut statuses = Box::pin(status_sub.async_stream());
    patch_pub.wait_for_subscription(&node.node).await;
    all_pub.wait_for_subscription(&node.node).await;

    // What the controller must command for positions `pos` and patch message `m`, and the mass.
    let task = task_from_assignment(&mine, 1).unwrap();
    let mates: Vec<usize> = mine.robot_ids.iter().filter(|&&r| r != 1).map(|&r| r as usize - 1).collect();
    let params = plan.selection.controller_params();
    let expect = |pos: &[coverage_core::geom::Vec2], m: &DensityPatch| {
        let (g, patch) = patch_from_msg(m).unwrap();
        let rr = RegionRaster::new(g, task.hull.clone());
        let teammates: Vec<_> = mates.iter().map(|&i| pos[i]).collect();
        let others: Vec<_> = pos[1..].to_vec();
        let inp =
            ControlInputs { position: pos[0], teammates: &teammates, others: &others, patch: &patch, raster: &rr };
        let o = control(&task, &params, &inp, &mut Vec::new());
        (o.cbf.u, o.integrals.mass)
    };
    // The mass the controller reported for step k.
    let mut mass_of = async |k: u64| loop {
        let (s, _) =
            tokio::time::timeout(Duration::from_secs(5), statuses.next()).await.expect("status").unwrap().unwrap();
        if s.step == k {
            break s.mass;
        }
    };
    // Robot 1 inside its region (from its centroid, 5 cm in x a step: the patch decides its
    // command); the others stay at their bases.
    let pos_at = |k: u64| {
        let mut p = bases.clone();
        p[0] = task.centroid + v2(0.05 * k as f64, 0.0);
        p
    };
    let patch_of = |state: &DensityState, k: u64| {
        patch_msg(&state.patch(pos_at(k)[0], radius), &model.geom, k, clock.stamp(k), 0, j)
    };
    // Publishes the poses of step k (and `patch`; re-sent until answered), returns the command for k.
    async fn answer<S>(
        k: u64,
        patch: Option<&DensityPatch>,
        pos: Vec<coverage_core::geom::Vec2>,
        (clock, all_pub, patch_pub, cmds): (StepClock, &Publisher<PoseArray>, &Publisher<DensityPatch>, &mut S),
    ) -> coverage_core::geom::Vec2
    where
        S: futures::Stream<Item = ros2_client::ReadResult<(TwistStamped, ros2_client::MessageInfo)>> + Unpin,
    {
        let t0 = std::time::Instant::now();
        loop {
            if let Some(m) = patch {
                patch_pub.publish(m.clone()).unwrap();
            }
            all_pub.publish(pose_array(&pos, clock.stamp(k))).unwrap();
            match tokio::time::timeout(Duration::from_millis(250), cmds.next()).await {
                Ok(Some(Ok((c, _)))) if c.header.stamp == clock.stamp(k) => break velocity(&c),
                _ => assert!(t0.elapsed() < Duration::from_secs(10), "no command for step {k} within 10 s"),
            }
        }
    }

    // Step 0 with its patch; steps 1–3 without a new one: each is answered with patch 0.
    let p0 = patch_of(&state, 0);
    let u = answer(0, Some(&p0), pos_at(0), (clock, &all_pub, &patch_pub, &mut cmds)).await;
    assert_eq!((u, mass_of(0).await), expect(&pos_at(0), &p0));
    let mut seen = Vec::new();
    for k in 1..=3 {
        let u = answer(k, None, pos_at(k), (clock, &all_pub, &patch_pub, &mut cmds)).await;
        let m = mass_of(k).await;
        assert_eq!((u, m), expect(&pos_at(k), &p0), "step {k} is answered at once with patch 0");
        seen.push(m);
    }
    assert!(seen.windows(2).all(|w| w[0] != w[1]), "the mass follows the new positions: {seen:?}");
    // A newer patch (φ after two decay steps, step 2) is used from then on.
    for k in 0..2 {
        let s = coverage_core::coverage::Sensor { position: pos_at(k)[0], radius, neighbours: &[] };
        state.step(&[s], &[]);
    }
    let p2 = patch_of(&state, 2);
    assert_ne!(p2.values, p0.values);
    patch_pub.publish(p2.clone()).unwrap();
    let t_last_patch = std::time::Instant::now();
    // Step 4 may still be answered with patch 0 if patch 2 is not in yet: wait for the step whose
    // command is computed from patch 2.
    let mut k = 4;
    loop {
        let u = answer(k, None, pos_at(k), (clock, &all_pub, &patch_pub, &mut cmds)).await;
        let got = (u, mass_of(k).await);
        if got == expect(&pos_at(k), &p2) {
            break;
        }
        assert_eq!(got, expect(&pos_at(k), &p0), "step {k}: neither patch 0 nor patch 2");
        assert!(k < 20, "patch 2 never used");
        k += 1;
    }

    // No more patches: poses keep coming every 50 ms. After the staleness limit, one zero command
    // and then no answer to any pose.
    let mut zero_at = None;
    let mut after_zero = 0;
    while t_last_patch.elapsed() < stale * 2 + Duration::from_millis(500) {
        k += 1;
        all_pub.publish(pose_array(&pos_at(k), clock.stamp(k))).unwrap();
        while let Ok(Some(Ok((c, _)))) = tokio::time::timeout(Duration::from_millis(50), cmds.next()).await {
            let u = velocity(&c);
            if zero_at.is_some() {
                after_zero += 1;
            } else if u == v2(0.0, 0.0) {
                zero_at = Some(t_last_patch.elapsed());
            } else {
                let s = clock.step(&c.header.stamp).unwrap();
                assert_eq!(u, expect(&pos_at(s), &p2).0, "step {s} answered with patch 2 while it is fresh");
            }
        }
    }
    let zero_at = zero_at.expect("a zero command once patch 2 is stale");
    assert!(zero_at >= stale, "zero command after {zero_at:?}, before the {stale:?} limit");
    assert_eq!(after_zero, 0, "no command after the zero command while the patch is stale");
    stop.fire();
    let out = ctl.await.unwrap();
    assert_eq!(out.stale_events, 1);
    drop((cmds, statuses));
    drop((apub, all_pub, patch_pub, cmd_sub, status_sub));
    node.shutdown().await;
    drop(feeder_ctx);
    drop(ctx);
}

/// Many readers created at once on one participant (a node's parameter services, a 50-robot
/// swarm_sim's subscriptions, many nodes starting in one process), with a second participant on
/// the domain to which each is announced. RustDDS hands each new reader to its event loop through
/// a bounded channel (100) and used to fail the creation ("Cannot add DataReader … sending on a
/// full channel") when the user threads outran a busy event loop; the vendored copy now waits for
/// room. Created with ros2-client directly (our `RosNode::subscription` no longer retries), and the
/// last reader must receive. On an idle machine this passed before the change too (the event loop
/// kept up: 1000 readers in ~0.7 s): the failure needs an event loop busy with other work, as in a
/// large graph's start-up.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hundreds_of_readers_created_at_once_all_work() {
    use coverage_msgs::rosgraph_msgs::Clock;
    const N: usize = 500;
    let ctx = context(101).unwrap();
    // A second participant on the domain: each new reader is also announced to it (SEDP), which
    // keeps the first participant's event loop busy while the readers pour in.
    let other = context(101).unwrap();
    let mut other_node = RosNode::new(&other, "/", "test_many_readers_peer").unwrap();
    let mut node = RosNode::new(&ctx, "/", "test_many_readers").unwrap();
    let q = qos::stream();
    let peer_readers: Vec<_> =
        (0..N).map(|i| other_node.subscription::<Clock>(&format!("/many_readers/t{i}"), &q).unwrap()).collect();
    let topics: Vec<_> = (0..N)
        .map(|i| {
            let name = ros2_client::Name::parse(&format!("/many_readers/t{i}")).unwrap();
            let t = ros2_client::MessageTypeName::new("rosgraph_msgs", "Clock");
            node.node.create_topic(&name, t, &q).unwrap()
        })
        .collect();
    let t0 = std::time::Instant::now();
    let subs: Vec<ros2_client::Subscription<Clock>> = topics
        .iter()
        .enumerate()
        .map(|(i, t)| node.node.create_subscription(t, Some(q.clone())).unwrap_or_else(|e| panic!("reader {i}: {e:?}")))
        .collect();
    eprintln!("{N} readers created in {:?}", t0.elapsed());
    // The last one created receives (the event loop has built every reader before it).
    let last = topics.last().unwrap();
    let publ = node.node.create_publisher::<Clock>(last, Some(q.clone())).unwrap();
    // Published until it arrives (no `wait_for_subscription`: a node's spinner may never report a
    // reader of its own participant created before the writer; seen hanging once).
    let mut st = Box::pin(subs.last().unwrap().async_stream());
    let t_match = std::time::Instant::now();
    let got = loop {
        publ.publish(Clock { clock: Time::new(1, 2) }).unwrap();
        if let Ok(Some(Ok((m, _)))) = tokio::time::timeout(Duration::from_millis(200), st.next()).await {
            break m;
        }
        assert!(t_match.elapsed() < Duration::from_secs(30), "the last of {N} readers received nothing in 30 s");
    };
    assert_eq!(got.clock, Time::new(1, 2));
    drop(st);
    drop((subs, publ));
    drop(peer_readers);
    node.shutdown().await;
    other_node.shutdown().await;
    drop((ctx, other));
}
