//! A mission that survives its own nodes: `swarm launch launch_specs/demo.yaml` in real time with the
//! real node binaries as processes, watched over DDS from this process (every step's poses, every
//! plan version). The node binaries must sit beside `swarm` (`cargo test --workspace` builds them).
//!
//! Properties:
//! * a controller killed (SIGKILL) under the launcher: its robot is at zero velocity within the
//!   spec's one dead-man limit (`stale_after_ms`, 500 ms, which is also swarm_sim's command
//!   timeout) plus one step, the stop distance is measured; the launcher logs the exit and the
//!   restart, the others keep flying, and the respawned controller flies its robot again;
//! * a density server killed likewise: its robots stop, it is respawned, they fly again;
//! * with re-allocation on, the robot of a controller dead longer than `lost_after_s` is left out
//!   of a new plan version and, once its respawned controller reports, taken back by a later one
//!   (no sooner than `rejoin_after_s` after the respawn), and flies again;
//! * the launch ends with swarm_sim (exit 0: respawned nodes are no failure) and leaves no process.
//!
//! Every wait is on an event (a line printed, a step's poses, a plan version) under a deadline.
//! ROS domains 130 and 131; the two runs are serialised (each is a dozen processes on a small
//! machine).

mod common;

use common::launcher::{gone, Launch};
use coverage_core::geom::Vec2;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_nodes::conv::StepClock;
use coverage_nodes::ros::{context, RosNode};
use coverage_nodes::topics;
use futures::StreamExt;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::watch;

static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// The demo's dead-man limit (`stale_after_ms`) and the sim's step.
const LIMIT_S: f64 = 0.5;
const DT_S: f64 = 0.02;
/// The paper config's per-axis speed bound: a robot flies at most √2 × this.
const U_MAX: f64 = 1.0;
/// Deadline for the start-up (debug binaries, a dozen processes on two cores).
const STARTUP: Duration = Duration::from_secs(120);
const WAIT: Duration = Duration::from_secs(30);

/// A plan version as the watcher saw it: when its latest new region came, how many regions it has,
/// and its regions (region index → robot ids).
type Version = (Instant, usize, BTreeMap<u32, Vec<u32>>);

/// What the watcher saw: every step's positions with their arrival time, every plan version.
#[derive(Default)]
struct Seen {
    steps: BTreeMap<u64, (Instant, Vec<Vec2>)>,
    versions: BTreeMap<u32, Version>,
}

impl Seen {
    fn pos(&self, k: u64, robot: usize) -> Vec2 {
        self.steps.range(..=k).next_back().unwrap_or_else(|| panic!("no poses up to step {k}")).1 .1[robot - 1]
    }

    /// Robot `robot` (1-based) moved between the poses of steps a and b.
    fn moved(&self, robot: usize, a: u64, b: u64) -> bool {
        (self.pos(b, robot) - self.pos(a, robot)).norm() > 1e-9
    }

    /// The first step s ≥ `from` after which robot `robot` stays exactly still until step `until`.
    fn still_from(&self, robot: usize, from: u64, until: u64) -> Option<u64> {
        let ks: Vec<u64> = self.steps.range(from..=until).map(|(k, _)| *k).collect();
        let mut first = None;
        for w in ks.windows(2).rev() {
            if (self.steps[&w[1]].1[robot - 1] - self.steps[&w[0]].1[robot - 1]).norm() > 0.0 {
                break;
            }
            first = Some(w[0]);
        }
        first
    }

    /// The complete plan versions in order: (version, arrival of its last region, robot ids).
    fn complete_versions(&self) -> Vec<(u32, Instant, BTreeSet<u32>)> {
        self.versions
            .iter()
            .filter(|(_, (_, count, regions))| regions.len() == *count)
            .map(|(v, (t, _, regions))| (*v, *t, regions.values().flatten().copied().collect()))
            .collect()
    }
}

/// Watches `/swarm/poses` and `/swarm/region_assignments` on `domain`; `latest` follows the newest step.
struct Watcher {
    seen: Arc<Mutex<Seen>>,
    /// Signalled whenever `seen` changes.
    changed: Arc<tokio::sync::Notify>,
    latest: watch::Receiver<u64>,
    task: tokio::task::JoinHandle<()>,
}

impl Watcher {
    fn start(domain: u16) -> Watcher {
        let seen = Arc::new(Mutex::new(Seen::default()));
        let (tx, latest) = watch::channel(0u64);
        let changed = Arc::new(tokio::sync::Notify::new());
        let clock = StepClock::new(DT_S).unwrap();
        let s = seen.clone();
        let ch = changed.clone();
        let task = tokio::spawn(async move {
            let ctx = context(domain).unwrap();
            let mut node = RosNode::new(&ctx, "/", "test_launch_watcher").unwrap();
            let poses = node.subscription::<PoseArray>(topics::POSES, &topics::qos_of(topics::POSES, 1)).unwrap();
            let plans = node
                .subscription::<RegionAssignment>(topics::ASSIGNMENTS, &topics::qos_of(topics::ASSIGNMENTS, 8))
                .unwrap();
            let mut p = Box::pin(poses.async_stream());
            let mut a = Box::pin(plans.async_stream());
            loop {
                tokio::select! {
                    Some(r) = p.next() => {
                        let Ok((m, _)) = r else { continue };
                        let Some(k) = clock.step(&m.header.stamp) else { continue };
                        let pos = m.poses.iter().map(|q| Vec2::new(q.position.x, q.position.y)).collect();
                        s.lock().unwrap().steps.insert(k, (Instant::now(), pos));
                        ch.notify_waiters();
                        tx.send_if_modified(|l| if k > *l { *l = k; true } else { false });
                    }
                    Some(r) = a.next() => {
                        let Ok((m, _)) = r else { continue };
                        let mut seen = s.lock().unwrap();
                        let v = seen.versions.entry(m.plan_version).or_insert((Instant::now(), m.region_count as usize, BTreeMap::new()));
                        if v.2.insert(m.region_index, m.robot_ids.clone()).is_none() {
                            v.0 = Instant::now();
                        }
                        drop(seen);
                        ch.notify_waiters();
                    }
                    else => break,
                }
            }
        });
        Watcher { seen, changed, latest, task }
    }

    /// Waits until the poses of step `k` (or a later one) arrived; returns the newest step.
    async fn step(&mut self, k: u64, deadline: Duration, l: &Launch) -> u64 {
        match tokio::time::timeout(deadline, self.latest.wait_for(|&s| s >= k)).await {
            Ok(Ok(s)) => *s,
            _ => panic!("no poses of step {k} within {deadline:?}; launcher stderr: {:#?}", l.seen_err),
        }
    }

    fn latest(&self) -> u64 {
        *self.latest.borrow()
    }

    /// Waits until `pred` holds of what the watcher collected, re-checked at each change, within
    /// `deadline`.
    async fn until<T>(&self, what: &str, deadline: Duration, pred: impl Fn(&Seen) -> Option<T>) -> T {
        let t0 = Instant::now();
        loop {
            // Registered before the check, so a change between the check and the wait is not missed.
            let notified = self.changed.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if let Some(v) = pred(&self.seen.lock().unwrap()) {
                return v;
            }
            let left = deadline.saturating_sub(t0.elapsed());
            assert!(tokio::time::timeout(left, notified).await.is_ok(), "{what}: not within {deadline:?}");
        }
    }
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn require_binaries() {
    let dir = Path::new(env!("CARGO_BIN_EXE_swarm")).parent().unwrap().to_path_buf();
    for exe in ["swarm_sim", "task_allocator", "density_server", "coverage_controller"] {
        assert!(dir.join(exe).exists(), "{exe} is not built beside swarm: run `cargo test --workspace`");
    }
}

/// The pid in the newest `[launch] started|respawned [LABEL] pid N` line.
async fn pid_of(l: &mut Launch, label: &str) -> i32 {
    let start = format!("[launch] started [{label}] pid ");
    let line = l.expect(true, &start, |s| s.starts_with(&start)).await;
    line[start.len()..].split(':').next().unwrap().parse().unwrap()
}

fn kill(pid: i32) -> Instant {
    let t = Instant::now();
    // SAFETY: kill(2) on a node process the launcher started and reported.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0, "kill -9 {pid}");
    t
}

/// Every pid the launcher reported starting.
fn started_pids(l: &Launch) -> Vec<i32> {
    l.seen_err
        .iter()
        .filter_map(|s| s.strip_prefix("[launch] ")?.split_once(" pid ").map(|(_, rest)| rest))
        .filter_map(|rest| rest.split([':', ' ']).next()?.parse().ok())
        .collect()
}

/// Waits for the launch to end with swarm_sim; it must exit 0 and leave no node process.
async fn finish_clean(l: &mut Launch) {
    let st = l.finish().await;
    assert_eq!(st.code(), Some(0), "the launch must end cleanly: {:#?}", l.seen_err);
    l.assert_stderr("node 'swarm_sim' finished (exit code 0); it is on_exit: shutdown, so the launch ends");
    let pids = started_pids(l);
    assert!(pids.len() >= 10, "{pids:?}");
    for p in pids {
        assert!(gone(p), "process {p} outlived the launch");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_controller_stops_within_the_dead_man_limit_and_its_respawn_flies_again() {
    require_binaries();
    let _one = ONE_AT_A_TIME.lock().await;
    let domain = "130";
    let mut w = Watcher::start(130);
    let spec = root().join("launch_specs/demo.yaml");
    let mut l = Launch::start_with(
        &[spec.to_str().unwrap(), "duration:=18", "viz:=false"],
        &[("ROS_DOMAIN_ID", domain), ("RUST_LOG", "warn")],
    );
    let ctl2 = pid_of(&mut l, "coverage_controller-2").await;
    let ds1 = pid_of(&mut l, "density_server").await;

    // Robot 2's controller, 3 s into the run.
    let k_kill = w.step(150, STARTUP, &l).await;
    assert!(w.seen.lock().unwrap().moved(2, k_kill - 20, k_kill), "robot 2 was moving before the kill");
    let t_kill = kill(ctl2);
    let exited =
        "[launch] node 'coverage_controller-2' exited with signal 9 (SIGKILL); respawning in 1 s (respawn 1, no limit)";
    l.expect(true, exited, |s| s == exited).await;
    let respawned = "[launch] respawned [coverage_controller-2] pid ";
    let line = l.expect(true, respawned, |s| s.starts_with(respawned)).await;
    let k_respawn = w.latest();
    let new_pid: i32 = line[respawned.len()..].split(' ').next().unwrap().parse().unwrap();
    assert_ne!(new_pid, ctl2);
    assert!(t_kill.elapsed() >= Duration::from_secs(1), "respawned before its delay");

    // Robot 2 at zero within the limit plus one step: the poses of the first step after which it
    // stands still arrive no later than that (plus delivery).
    let still = w
        .until("robot 2 standing still after the kill", WAIT, |s| {
            s.still_from(2, k_kill, k_respawn).filter(|&k| s.steps.range(k + 1..).next().is_some())
        })
        .await;
    let (stop_s, stop_m, speed) = {
        let s = w.seen.lock().unwrap();
        let (t_still, _) = s.steps.range(still + 1..).next().map(|(_, v)| v.clone()).unwrap();
        let p0 = s.pos(k_kill, 2);
        let v = (p0 - s.pos(k_kill - 1, 2)).norm() / DT_S;
        (t_still.saturating_duration_since(t_kill).as_secs_f64(), (s.pos(still, 2) - p0).norm(), v)
    };
    eprintln!(
        "robot 2 at zero {stop_s:.3} s after its controller was killed (limit {LIMIT_S} s + one step), {stop_m:.3} m \
         from where it was, flying at {speed:.2} m/s; {} steps",
        still - k_kill
    );
    assert!(stop_s <= LIMIT_S + DT_S + 0.03, "robot 2 at zero only {stop_s:.3} s after the kill");
    assert!(stop_m <= std::f64::consts::SQRT_2 * U_MAX * (LIMIT_S + 2.0 * DT_S), "stop distance {stop_m:.3} m");
    // The others kept flying while robot 2 had no controller.
    for i in [1, 3, 4, 5, 6] {
        assert!(w.seen.lock().unwrap().moved(i, k_kill, k_respawn), "robot {i} kept flying");
    }
    // The respawned controller flies robot 2 again.
    w.step(k_respawn + 150, WAIT, &l).await;
    assert!(w.seen.lock().unwrap().moved(2, k_respawn + 50, k_respawn + 150), "robot 2 flies again");

    // Region 1's density server, 10 s in: its robots stop, it is respawned, they fly again.
    let k_kill_ds = w.step(500, WAIT, &l).await;
    let region1: Vec<usize> = {
        let s = w.seen.lock().unwrap();
        let v1 = s.complete_versions();
        let regions = &s.versions[&v1[0].0].2;
        regions[&1].iter().map(|&r| r as usize).collect()
    };
    assert!(!region1.is_empty());
    kill(ds1);
    let exited =
        "[launch] node 'density_server' exited with signal 9 (SIGKILL); respawning in 1 s (respawn 1, no limit)";
    l.expect(true, exited, |s| s == exited).await;
    l.expect(true, "density_server respawned", |s| s.starts_with("[launch] respawned [density_server] pid ")).await;
    let k_ds_back = w.latest();
    for &i in &region1 {
        let s = w.seen.lock().unwrap();
        let st = s.still_from(i, k_kill_ds, k_ds_back);
        assert!(st.is_some_and(|k| k <= k_kill_ds + 35), "robot {i} of region 1 stopped: still from {st:?}");
    }
    w.step(k_ds_back + 150, WAIT, &l).await;
    for &i in &region1 {
        assert!(w.seen.lock().unwrap().moved(i, k_ds_back + 50, k_ds_back + 150), "robot {i} flies again");
    }
    finish_clean(&mut l).await;
    assert_eq!(l.seen_err.iter().filter(|s| s.starts_with("[launch] respawned ")).count(), 2);
    let min = {
        let s = w.seen.lock().unwrap();
        s.steps.values().map(|(_, p)| coverage_core::world::min_pairwise_distance(p)).fold(f64::INFINITY, f64::min)
    };
    assert!(min >= 0.15, "min distance {min} < D");
    w.task.abort();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_reallocation_a_respawned_controller_returns_through_the_membership_rules() {
    require_binaries();
    let _one = ONE_AT_A_TIME.lock().await;
    let (lost_after, rejoin_after) = (1.5, 2.0);
    let cfg = std::env::temp_dir().join(format!("swarm-launch-respawn-{}.yaml", std::process::id()));
    let paper = std::fs::read_to_string(root().join("config/paper.yaml")).unwrap();
    std::fs::write(
        &cfg,
        format!(
            "{paper}\nadaptive:\n  reallocation: {{ enabled: true, lost_after_s: {lost_after}, rejoin_after_s: {rejoin_after}, \
             min_interval_s: 0.5 }}\n"
        ),
    )
    .unwrap();
    let mut w = Watcher::start(131);
    let spec = root().join("launch_specs/demo.yaml");
    let config_arg = format!("config:={}", cfg.display());
    // A respawn delay above lost_after_s: the robot is left out before its controller returns.
    let mut l = Launch::start_with(
        &[spec.to_str().unwrap(), &config_arg, "duration:=16", "viz:=false", "respawn_delay:=3"],
        &[("ROS_DOMAIN_ID", "131"), ("RUST_LOG", "warn")],
    );
    let ctl2 = pid_of(&mut l, "coverage_controller-2").await;
    w.step(150, STARTUP, &l).await;
    let t_kill = kill(ctl2);
    let respawned = "[launch] respawned [coverage_controller-2] pid ";
    // Left out: a complete version without robot 2, within lost_after_s + 1 s of the kill.
    let (v_out, t_out) = w
        .until("a plan version without robot 2", WAIT, |s| {
            s.complete_versions().into_iter().find(|(_, _, ids)| !ids.contains(&2)).map(|(v, t, _)| (v, t))
        })
        .await;
    let left_out_s = t_out.saturating_duration_since(t_kill).as_secs_f64();
    assert!(left_out_s <= lost_after + 1.0, "robot 2 left out {left_out_s:.2} s after the kill");
    l.expect(true, respawned, |s| s.starts_with(respawned)).await;
    let t_respawn = Instant::now();
    let k_respawn = w.latest();
    // Taken back by a later version, no sooner than rejoin_after_s after the respawn.
    let (v_back, t_back) = w
        .until("a later plan version with robot 2", WAIT, |s| {
            s.complete_versions().into_iter().find(|(v, _, ids)| *v > v_out && ids.contains(&2)).map(|(v, t, _)| (v, t))
        })
        .await;
    let back_s = t_back.saturating_duration_since(t_respawn).as_secs_f64();
    assert!(
        back_s >= rejoin_after,
        "robot 2 taken back {back_s:.2} s after its respawn (rejoin_after_s {rejoin_after})"
    );
    eprintln!(
        "re-allocation: robot 2 left out (version {v_out}) {left_out_s:.2} s after the kill, back (version {v_back}) \
         {back_s:.2} s after the respawn"
    );
    // Still while left out (up to the last step before the version arrived), flying again once back.
    let k_back = {
        let s = w.seen.lock().unwrap();
        let before = s.steps.iter().filter(|(_, (t, _))| *t <= t_back).map(|(k, _)| *k).next_back().unwrap();
        assert!(!s.moved(2, k_respawn, before), "robot 2 stands still until it is taken back");
        before
    };
    w.step(k_back + 100, WAIT, &l).await;
    assert!(w.seen.lock().unwrap().moved(2, k_back + 10, k_back + 100), "robot 2 flies again in version {v_back}");
    finish_clean(&mut l).await;
    let _ = std::fs::remove_file(&cfg);
    w.task.abort();
}
