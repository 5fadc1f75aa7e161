//! Fault injection on whole node processes (the real binaries), real time at 50 Hz: kill -9, stop
//! (SIGSTOP) / continue and restart of node kinds in one run, watched over DDS from this process.
//!
//! Properties: a robot whose controller is killed is at zero velocity within the sim's command
//! timeout plus a few steps and moves again once a new controller process starts (while the
//! allocator runs: a new controller learns its assignment from it); the robots of a
//! stopped density server are at zero velocity within the staleness limit plus a few steps and
//! move again after it continues; killing the allocator changes nothing; the other robots keep
//! working throughout; no pair comes closer than D; every other process survives.

mod common;

use common::*;
use coverage_core::geom::Vec2;
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_nodes::ros::{context, RosNode};
use coverage_nodes::topics;
use futures::StreamExt;
use std::collections::BTreeMap;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

const DOMAIN: u16 = 105;

fn config_path() -> String {
    format!("{}/../config/paper.yaml", env!("CARGO_MANIFEST_DIR"))
}

fn spawn(exe: &str, args: &[String], log: &std::path::Path) -> Child {
    let f = std::fs::File::create(log).unwrap();
    Command::new(exe)
        .args(args)
        .env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(f)
        .spawn()
        .expect("spawn node")
}

fn signal(c: &Child, sig: &str) {
    let ok = Command::new("kill").arg(format!("-{sig}")).arg(c.id().to_string()).status().unwrap().success();
    assert!(ok, "kill -{sig} {}", c.id());
}

fn controller(i: usize, log: &std::path::Path) -> Child {
    let args: Vec<String> =
        ["--robot", &i.to_string(), "--stale-after-ms", "300"].iter().map(|s| s.to_string()).collect();
    spawn(env!("CARGO_BIN_EXE_coverage_controller"), &args, log)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_stopped_and_restarted_nodes_in_real_time() {
    let (l, duration) = (3usize, 14.0);
    let cfg = config(duration);
    let plan = plan(cfg.clone(), l, 0);
    let n = plan.selection.robots;
    let clock = plan.selection.clock;
    let region_of = plan.allocate().1.maco.region_of_robot;
    let d_min = cfg.control.cbf.collision_distance_m;
    let dir = std::env::temp_dir().join(format!("swarm-processes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = |name: &str| dir.join(format!("{name}.log"));
    let scen = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["--config", &config_path(), "--scenario", SCENARIO, "--regions", &l.to_string()]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    // Robot 1's controller is killed; the density server of a region without robot 1 is stopped.
    let stopped_region = (0..l).find(|&j| j != region_of[0] && region_of.contains(&j)).expect("another region");
    let mut alloc = Some(spawn(env!("CARGO_BIN_EXE_task_allocator"), &scen(&[]), &log("task_allocator")));
    let dens: Vec<Child> = (1..=l)
        .map(|j| {
            spawn(
                env!("CARGO_BIN_EXE_density_server"),
                &["--region".into(), j.to_string()],
                &log(&format!("density_{j}")),
            )
        })
        .collect();
    let mut ctls: Vec<Option<Child>> = (1..=n).map(|i| Some(controller(i, &log(&format!("controller_{i}"))))).collect();
    let record = dir.join("run.json");
    let record_arg = record.display().to_string();
    let dur = duration.to_string();
    let mut sim = spawn(
        env!("CARGO_BIN_EXE_swarm_sim"),
        &scen(&[
            "--mode",
            "realtime",
            "--duration-s",
            &dur,
            "--cmd-timeout-ms",
            "500",
            "--record",
            &record_arg,
            "--progress",
            "false",
        ]),
        &log("swarm_sim"),
    );

    // Watch every step's poses; inject the faults at fixed steps.
    // The allocator last: a restarted controller learns its assignment from the allocator's
    // transient-local samples, so it needs a running allocator.
    let (k_kill, k_stop, k_restart, k_cont, k_alloc) = (100u64, 150u64, 200u64, 250u64, 320u64);
    let ctx = context(DOMAIN).unwrap();
    let mut node = RosNode::new(&ctx, "/", "test_fault_watcher").unwrap();
    let sub = node.subscription::<PoseArray>(topics::POSES, &topics::qos_of(topics::POSES, 1)).unwrap();
    let mut traj: BTreeMap<u64, Vec<Vec2>> = BTreeMap::new();
    let last_step = (duration / cfg.simulation.dt_s).round() as u64;
    {
        let mut st = Box::pin(sub.async_stream());
        loop {
            let next = tokio::time::timeout(Duration::from_secs(90), st.next()).await;
            let Ok(Some(r)) = next else { panic!("no poses for 90 s (logs: {})", dir.display()) };
            let Ok((p, _)) = r else { continue };
            let Some(k) = clock.step(&p.header.stamp) else { continue };
            let prev = traj.keys().next_back().copied();
            traj.insert(k, p.poses.iter().map(|q| Vec2::new(q.position.x, q.position.y)).collect());
            let crossed = |at: u64| prev.is_none_or(|pk| pk < at) && k >= at;
            if crossed(k_kill) {
                signal(ctls[0].as_ref().unwrap(), "KILL");
                let _ = ctls[0].take().unwrap().wait();
            }
            if crossed(k_stop) {
                signal(&dens[stopped_region], "STOP");
            }
            if crossed(k_alloc) {
                let mut a = alloc.take().unwrap();
                signal(&a, "KILL");
                let _ = a.wait();
            }
            if crossed(k_cont) {
                signal(&dens[stopped_region], "CONT");
            }
            if crossed(k_restart) {
                ctls[0] = Some(controller(1, &log("controller_1_restarted")));
            }
            if k >= last_step {
                break;
            }
        }
    }
    drop(sub);
    node.shutdown().await;
    drop(ctx);
    let status = sim.wait().unwrap();
    let sim_log = std::fs::read_to_string(log("swarm_sim")).unwrap_or_default();
    assert!(status.success(), "swarm_sim: {status}\n{sim_log}");
    // Every process not killed is still alive.
    let mut alive = Vec::new();
    for (j, mut d) in dens.into_iter().enumerate() {
        alive.push((format!("density_server {}", j + 1), d.try_wait().unwrap().is_none()));
        let _ = Command::new("kill").arg("-INT").arg(d.id().to_string()).status();
        let _ = d.wait();
    }
    for (i, c) in ctls.iter_mut().enumerate() {
        let mut c = c.take().unwrap();
        alive.push((format!("coverage_controller {}", i + 1), c.try_wait().unwrap().is_none()));
        let _ = Command::new("kill").arg("-INT").arg(c.id().to_string()).status();
        let _ = c.wait();
    }
    for (what, ok) in &alive {
        assert!(ok, "{what} died (logs: {})", dir.display());
    }

    let moved = |i: usize, a: u64, b: u64| -> bool {
        match (traj.range(a..).next(), traj.range(..=b).next_back()) {
            (Some((_, pa)), Some((_, pb))) => (pb[i] - pa[i]).norm() > 1e-9,
            _ => panic!("no poses between steps {a} and {b}"),
        }
    };
    // The step from which robot i stays still until `until` (the first of the still run).
    let still_from = |i: usize, from: u64, until: u64| -> u64 {
        let ks: Vec<u64> = traj.range(from..=until).map(|(k, _)| *k).collect();
        let mut first = until;
        for w in ks.windows(2).rev() {
            if (traj[&w[1]][i] - traj[&w[0]][i]).norm() > 1e-12 {
                break;
            }
            first = w[0];
        }
        first
    };
    let steps = |d: Duration| (d.as_secs_f64() / cfg.simulation.dt_s).ceil() as u64;
    // Robot 1: still within the command timeout (500 ms = 25 steps) + 5, until its new controller.
    assert!(moved(0, k_kill - 20, k_kill), "robot 1 was moving before its controller was killed");
    let s1 = still_from(0, k_kill, k_restart);
    assert!(s1 <= k_kill + steps(Duration::from_millis(500)) + 5, "robot 1 still from step {s1} (killed at {k_kill})");
    assert!(moved(0, k_restart, last_step), "robot 1 moves again under its restarted controller");
    // The stopped server's robots: still within the staleness limit (15 steps) + 8, until it continues.
    for i in (0..n).filter(|&i| region_of[i] == stopped_region) {
        assert!(moved(i, k_stop - 20, k_stop), "robot {} was moving before its server stopped", i + 1);
        let s = still_from(i, k_stop, k_cont);
        assert!(
            s <= k_stop + steps(Duration::from_millis(300)) + 8,
            "robot {} still from step {s} (stopped at {k_stop})",
            i + 1
        );
        assert!(moved(i, k_cont, last_step), "robot {} moves again after its server continued", i + 1);
    }
    // The others kept working, the allocator's death included.
    for i in (1..n).filter(|&i| region_of[i] != stopped_region) {
        assert!(moved(i, k_kill, k_restart), "robot {} kept working", i + 1);
    }
    for i in 0..n {
        assert!(moved(i, k_alloc + 50, last_step), "robot {} kept working after the allocator died", i + 1);
    }
    let r: coverage_core::record::RunRecord =
        serde_json::from_str(std::fs::read_to_string(&record).unwrap().trim()).unwrap();
    assert!(r.min_distance_m >= d_min, "min distance {} < D = {d_min}", r.min_distance_m);
    let _ = std::fs::remove_dir_all(&dir);
}
