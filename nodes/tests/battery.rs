//! Batteries over DDS: swarm_sim integrates each robot's battery from the commands it applies
//! and publishes `sensor_msgs/msg/BatteryState` on `/robot_N/battery_state`.

mod common;
use common::next_version;

use common::*;
use coverage_core::battery::BatteryConfig;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use coverage_msgs::sensor_msgs::BatteryState;
use coverage_nodes::controller::{ControllerOptions, PoseSource, SyncPolicy};
use coverage_nodes::qos;
use coverage_nodes::ros::{context, RosNode};
use coverage_nodes::sim::{Mode, SimOptions};
use coverage_nodes::topics;
use futures::StreamExt;
use std::time::{Duration, Instant};

const DOMAIN: u16 = 170;

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn battery_state_carries_the_drain_of_the_applied_commands() {
    let duration_s = 4.0;
    let mut config = config(duration_s);
    config.adaptive.battery = BatteryConfig { enabled: true, ..Default::default() };
    let model = config.battery_model();
    let plan = plan(config, 3, 0);
    let n = plan.selection.robots;
    let final_step = (duration_s / plan.selection.dt_s()).round() as u64;
    let final_stamp = coverage_nodes::conv::StepClock::new(plan.selection.dt_s()).unwrap().stamp(final_step);
    let robots = [1usize, n];
    let (tx, rx) = tokio::sync::oneshot::channel::<Vec<(usize, BatteryState)>>();
    let sim = SimOptions { battery: Some(model.clone()), ..SimOptions::default() };
    // Batteries travel in the plan, so the controllers apply the return rule: it needs positions
    // from /swarm/poses (a robot flying home gets no patches).
    let ctl =
        |i| ControllerOptions { pose_source: PoseSource::Swarm, ..ControllerOptions::new(i, Duration::from_secs(5)) };
    let run = run_system_with(DOMAIN, plan.clone(), sim, ctl, |ctx| async move {
        // A reader of two robots' topics that keeps every sample until both sent the final step's.
        let mut node = RosNode::new(&ctx, "/", "test_battery_probe").unwrap();
        let subs: Vec<_> = robots
            .iter()
            .map(|&i| {
                let t = topics::battery_state(i);
                (i, node.subscription::<BatteryState>(&t, &topics::qos_of(&t, 3)).unwrap())
            })
            .collect();
        tokio::spawn(async move {
            let mut got = Vec::new();
            {
                let mut st = futures::stream::select_all(
                    subs.iter().map(|(i, s)| s.async_stream().map(move |r| (*i, r)).boxed()),
                );
                let mut done = [false; 2];
                while let Some((i, r)) = st.next().await {
                    let (m, _) = r.unwrap();
                    if m.header.stamp == final_stamp {
                        done[usize::from(i != robots[0])] = true;
                    }
                    got.push((i, m));
                    if done == [true, true] {
                        break;
                    }
                }
            }
            drop(subs);
            node.shutdown().await;
            let _ = tx.send(got);
        });
    })
    .await;
    assert!(run.sim.completed);
    let got =
        tokio::time::timeout(Duration::from_secs(20), rx).await.expect("the final step's battery states").unwrap();
    let c = &model.cfg;
    for &i in &robots {
        let e0 = c.initial_energy_j(i - 1, n);
        // Every robot flies from the first step on: never landed, so every step drains
        // (P_hover + k_travel‖u‖)·dt, which sums to P_hover·T + k_travel·(distance travelled).
        assert_eq!(run.sim.landed_steps[i - 1], 0, "robot {i}");
        assert!(run.sim.record.travel_m[i - 1] > 0.1, "robot {i} moved");
        let expect = e0 - c.hover_power_w * duration_s - c.travel_energy_j_per_m * run.sim.record.travel_m[i - 1];
        let e = run.sim.battery_j[i - 1];
        assert!((e - expect).abs() < 1e-6, "robot {i}: {e} J vs {expect} J");
        let last = got.iter().filter(|(r, _)| *r == i).map(|(_, m)| m).next_back().unwrap();
        assert_eq!(last.header.stamp, final_stamp);
        assert_eq!(last.header.frame_id, format!("robot_{i}"));
        assert!(last.present);
        assert_eq!(last.power_supply_status, BatteryState::POWER_SUPPLY_STATUS_DISCHARGING, "robot {i} flies");
        let pct = expect / c.capacity_j();
        assert!((f64::from(last.percentage) - pct).abs() < 1e-6, "robot {i}: {} vs {pct}", last.percentage);
        let ah = expect / 3600.0 / c.voltage_v;
        assert!((f64::from(last.charge) - ah).abs() < 1e-6 * ah.max(1.0), "robot {i}: {} Ah vs {ah}", last.charge);
        assert!(pct < e0 / c.capacity_j() - 1e-4, "robot {i}: the percentage fell ({pct})");
        // The samples are once a simulated second and never rise while flying.
        let ours: Vec<&BatteryState> = got.iter().filter(|(r, _)| *r == i).map(|(_, m)| m).collect();
        for w in ours.windows(2) {
            if w[1].power_supply_status == BatteryState::POWER_SUPPLY_STATUS_DISCHARGING {
                assert!(w[1].percentage <= w[0].percentage, "robot {i}: {} then {}", w[0].percentage, w[1].percentage);
            }
        }
    }
}

fn has(set: &[RegionAssignment], robot: u32) -> bool {
    set.iter().any(|a| a.robot_ids.contains(&robot))
}

/// Real time: the lowest robot's controller (which has its batteries from the assignment, not from
/// a config) applies the return rule to its battery state, flies
/// home and lands (swarm_sim charges it); silent while away, it is re-allocated out; charged,
/// it reports again and a later plan takes it back.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_low_robot_flies_home_its_region_is_reallocated_and_it_comes_back_charged() {
    let (domain, l) = (171, 3);
    let mut cfg = config(600.0);
    cfg.simulation.record_interval_s = 0.1;
    common::fast_reallocation(&mut cfg);
    // 0.3 Wh: robot 6 starts at 25 % (270 J) and is the first to fly home, within seconds.
    cfg.adaptive.battery = BatteryConfig { enabled: true, capacity_wh: 0.3, ..Default::default() };
    cfg.validate().unwrap();
    let model = cfg.battery_model();
    let plan = plan(cfg, l, 0);
    let n = plan.selection.robots;
    let low = n as u32;
    let ctx = context(domain).unwrap();
    let stop = Stop::new();
    let mut probe = RosNode::new(&ctx, "/", "test_battery_probe").unwrap();
    let sub = probe.subscription::<RegionAssignment>(topics::ASSIGNMENTS, &qos::latched(64)).unwrap();
    let bt = topics::battery_state(n);
    let bsub = probe.subscription::<BatteryState>(&bt, &topics::qos_of(&bt, 1)).unwrap();
    let mut st = Box::pin(sub.async_stream());
    let alloc = spawn_allocator(&ctx, &plan, &stop);
    let dens: Vec<_> = (1..=l).map(|j| spawn_density(&ctx, j, &stop)).collect();
    let ctls: Vec<_> = (1..=n)
        .map(|i| {
            let o = ControllerOptions {
                sync: SyncPolicy::Latest,
                pose_source: PoseSource::Swarm,
                ..ControllerOptions::new(i, Duration::from_millis(500))
            };
            spawn_controller_with(&ctx, o, &stop)
        })
        .collect();
    let v1 = next_version(&mut st, 0, Duration::from_secs(30)).await;
    assert!(has(&v1, low));
    let sim_stop = Stop::new();
    let sim = {
        let (ctx, plan, sig) = (ctx.clone(), plan.clone(), sim_stop.signal());
        let opts = SimOptions { mode: Mode::Realtime, battery: Some(model), ..SimOptions::default() };
        tokio::spawn(async move { run_sim(&ctx, &plan, opts, sig).await.expect("sim") })
    };
    // Flies home: silent, it is re-allocated out (the first to leave: the lowest battery).
    let mut v = next_version(&mut st, 1, Duration::from_secs(60)).await;
    assert!(!has(&v, low), "robot {low} is out of version {}", v[0].plan_version);
    for i in (1..n as u32).filter(|&i| has(&v, i)) {
        assert_eq!(v.iter().filter(|a| a.robot_ids.contains(&i)).count(), 1, "robot {i} in one region");
    }
    // It lands at its base: swarm_sim reports it charging (landed = at its base, zero command).
    let mut bs = Box::pin(bsub.async_stream());
    let mut least = f32::INFINITY;
    loop {
        let (m, _) = tokio::time::timeout(Duration::from_secs(60), bs.next())
            .await
            .expect("robot 6 charging within 60 s")
            .unwrap()
            .unwrap();
        least = least.min(m.percentage);
        if m.power_supply_status == BatteryState::POWER_SUPPLY_STATUS_CHARGING {
            break;
        }
    }
    assert!(least > 0.0, "robot {low} never ran empty ({least})");
    // Charged, it reports again and a later version takes it back.
    let t0 = Instant::now();
    while !has(&v, low) {
        let left = Duration::from_secs(90).checked_sub(t0.elapsed()).expect("robot 6 back within 90 s");
        v = next_version(&mut st, v[0].plan_version, left).await;
    }
    sim_stop.fire();
    let sim = sim.await.unwrap();
    assert!(sim.battery_j.iter().all(|&e| e > 0.0), "{:?}", sim.battery_j);
    assert!(sim.landed_steps[n - 1] > 0);
    stop.fire();
    alloc.await.unwrap();
    for d in futures::future::join_all(dens).await {
        d.unwrap();
    }
    for c in futures::future::join_all(ctls).await {
        c.unwrap();
    }
    drop((st, bs));
    drop((sub, bsub));
    probe.shutdown().await;
}
