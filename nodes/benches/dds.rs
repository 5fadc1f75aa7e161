//! DDS benchmarks (prints figures; not a timed test). Run: `cargo bench -p coverage-nodes` (release
//! profile; the node binaries are the release ones cargo builds for the bench).
//!
//! 1. Lockstep, every node a separate process (the release binaries), 6-robot paper scenario
//!    (clustered-heterogeneous, ℓ = 3): real-time factor = sim seconds / wall seconds of swarm_sim
//!    (start-up included), and CPU per step of each kind of process (Linux `/proc`). Once with
//!    `/clock` on every step (the default) and once with `--clock-every 5` (as the paper launch specs).
//! 2. Real-time 50 Hz: swarm_sim in this process, the other nodes as separate processes:
//!    pose → cmd_vel latency per robot (p50/p99), missed ticks; once with the controllers on
//!    `--sync step` (each waits for its step's patch) and once on `--sync latest`.
//!
//!    Flood (`BENCH_PARTS` includes `flood`): the real-time run of 2 with and without a flood of
//!    `BENCH_FLOOD_RATE` (5000) samples per second on `/robot_1/cmd_vel` from another participant
//!    (not robot 1's controller; half of them with a stamp that is not a step), A/B interleaved
//!    with alternating order: robots 2–6's pose → cmd_vel p50/p99 and the flooded/unflooded ratio.
//! 3. Scale: every node in this process, spread over `BENCH_SCALE_PARTICIPANTS` DDS participants
//!    (default 4: one participant's single event-loop thread is the bottleneck; a real deployment has
//!    one per robot process), n robots at 50 Hz: the largest
//!    n whose p99 latency stays below one period (20 ms) with ≤ 1 % missed ticks.
//!
//! 4. Security (only in `BENCH_PARTS=security`, and with `--features security`): plain and
//!    secured interleaved: the lockstep real-time factor and the real-time p99 of 1 and 2.
//!
//! Environment: `BENCH_PARTS` (default `lockstep,realtime,scale`), `BENCH_REPEATS` (3; the median
//! is printed with every run), `BENCH_LOCKSTEP_S` (120), `BENCH_REALTIME_S` (10), `BENCH_REALTIME_CLOCK_EVERY` (1),
//! `BENCH_REALTIME_SYNC` (`step,latest`: the controllers' `--sync`, one set of runs each),
//! `BENCH_REALTIME_SLOWEST` (set: print each run's 25 slowest steps), `BENCH_SCALE_SYNC` (`step`),
//! `BENCH_SCALE_N`
//! (`10,25,50,75,100`). DDS domains 36–59 (below the test and interop domains, and below 102 so
//! the DDS ports stay out of Linux's ephemeral port range).

use coverage_nodes::controller::{PoseSource, SyncPolicy};
use coverage_nodes::plan::Selection;
use coverage_nodes::sim::{run_swarm_sim, Mode, SimOptions};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

mod common;
use common::{bench_requested, clock_ticks, config_path, median, scenario_args, terminate, SCENARIO};

/// `step` or `latest` (the controllers' `--sync`, by its CLI value names).
fn parse_sync(s: &str) -> Option<SyncPolicy> {
    clap::ValueEnum::from_str(s, false).ok()
}

/// The `--sync` value name of `sync`.
fn sync_name(sync: SyncPolicy) -> String {
    clap::ValueEnum::to_possible_value(&sync).map(|v| v.get_name().to_string()).unwrap_or_default()
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn spawn(exe: &str, args: &[String], domain: u16) -> Child {
    spawn_secured(exe, args, domain, None)
}

/// DDS Security for a spawned node: the keystore and the node's enclave (the part "security").
type Secured<'a> = Option<(&'a std::path::Path, String)>;

/// [`spawn`], with `ROS_SECURITY_*` and `--ros-args --enclave` when `sec` is given.
fn spawn_secured(exe: &str, args: &[String], domain: u16, sec: Secured) -> Child {
    let mut cmd = Command::new(exe);
    cmd.args(args).env("ROS_DOMAIN_ID", domain.to_string()).env("RUST_LOG", "warn").stdout(Stdio::null());
    if let Some((ks, enclave)) = sec {
        cmd.env("ROS_SECURITY_ENABLE", "true")
            .env("ROS_SECURITY_KEYSTORE", ks)
            .env("ROS_SECURITY_STRATEGY", "Enforce")
            .args(["--ros-args", "--enclave", &enclave]);
    }
    cmd.spawn().expect("spawn node")
}

/// Allocator, density servers, controllers (each with `sync`): (kind, child); each node with its
/// enclave of keystore `ks` when given (density servers then take the launch specs' names,
/// `/region_J/density_server`, which their permissions name).
fn others_secured(
    domain: u16,
    l: usize,
    n: usize,
    sync: SyncPolicy,
    ks: Option<&std::path::Path>,
) -> Vec<(&'static str, Child)> {
    let sec = |e: String| ks.map(|k| (k, e));
    let mut c = vec![(
        "allocator",
        spawn_secured(
            env!("CARGO_BIN_EXE_task_allocator"),
            &scenario_args(l, &[]),
            domain,
            sec("/task_allocator".into()),
        ),
    )];
    for j in 1..=l {
        let mut args: Vec<String> = vec!["--region".into(), j.to_string()];
        if ks.is_some() {
            args.extend(
                ["--ros-args", "-r", &format!("__ns:=/region_{j}"), "-r", "__node:=density_server"].map(String::from),
            );
        }
        let s = sec(format!("/region_{j}/density_server"));
        c.push(("density", spawn_secured(env!("CARGO_BIN_EXE_density_server"), &args, domain, s)));
    }
    for i in 1..=n {
        let args: Vec<String> = vec!["--robot".into(), i.to_string(), "--sync".into(), sync_name(sync)];
        let s = sec(format!("/robot_{i}/coverage_controller"));
        c.push(("controller", spawn_secured(env!("CARGO_BIN_EXE_coverage_controller"), &args, domain, s)));
    }
    c
}

fn stop(children: Vec<(&'static str, Child)>) {
    for (_, mut c) in children {
        terminate(&mut c);
    }
}

/// CPU seconds (user + system) process `pid` has used so far (None elsewhere or once it has gone).
fn cpu_s(pid: u32) -> Option<f64> {
    static TICKS: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    common::cpu_s(pid, *TICKS.get_or_init(clock_ticks))
}

fn pct(v: &mut [Duration], p: f64) -> Duration {
    if v.is_empty() {
        return Duration::ZERO;
    }
    v.sort();
    v[((v.len() - 1) as f64 * p).round() as usize]
}

struct LockstepRun {
    factor: f64,
    /// CPU ms per step: sim, density servers, controllers, allocator, total.
    cpu: [f64; 5],
}

fn lockstep_once(domain: u16, duration: f64, extra: &[&str]) -> Option<LockstepRun> {
    lockstep_once_secured(domain, duration, extra, None)
}

fn lockstep_once_secured(
    domain: u16,
    duration: f64,
    extra: &[&str],
    ks: Option<&std::path::Path>,
) -> Option<LockstepRun> {
    let mut kids = others_secured(domain, 3, 6, SyncPolicy::Step, ks);
    // Let the other nodes finish their start-up (plan, participant) before the sim starts.
    std::thread::sleep(Duration::from_secs(2));
    let before: Vec<Option<f64>> = kids.iter().map(|(_, c)| cpu_s(c.id())).collect();
    let mut args = scenario_args(3, &["--duration-s", &duration.to_string(), "--progress", "false"]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut sim = Command::new(env!("CARGO_BIN_EXE_swarm_sim"));
    sim.env("ROS_DOMAIN_ID", domain.to_string()).env("RUST_LOG", "swarm_sim=info,warn").stderr(Stdio::piped());
    if let Some(ks) = ks {
        args.extend(["--ros-args", "--enclave", "/swarm_sim"].map(String::from));
        sim.env("ROS_SECURITY_ENABLE", "true").env("ROS_SECURITY_KEYSTORE", ks).env("ROS_SECURITY_STRATEGY", "Enforce");
    }
    let mut sim = sim.args(&args).spawn().expect("swarm_sim");
    let sim_pid = sim.id();
    let mut sim_cpu = None;
    while sim.try_wait().ok().flatten().is_none() {
        sim_cpu = cpu_s(sim_pid).or(sim_cpu);
        std::thread::sleep(Duration::from_millis(20));
    }
    let after: Vec<Option<f64>> = kids.iter().map(|(_, c)| cpu_s(c.id())).collect();
    let kinds: Vec<&str> = kids.iter().map(|(k, _)| *k).collect();
    kids.push(("none", spawn("true", &[], domain)));
    let out = sim.wait_with_output().expect("swarm_sim output");
    stop(kids);
    let err = String::from_utf8_lossy(&out.stderr);
    let Some(summary) = err.lines().rfind(|l| l.contains("steps in")) else {
        println!("    run failed (exit {:?}): {}", out.status.code(), err.lines().last().unwrap_or(""));
        return None;
    };
    // "… 6000 steps in 15.20 s wall (7.9× real time) …"
    let num_before = |tag: &str| -> Option<f64> {
        let i = summary.find(tag)?;
        summary[..i].split_whitespace().last()?.trim_start_matches('(').parse().ok()
    };
    let (steps, wall) = (num_before(" steps in")?, num_before(" s wall")?);
    let factor = steps * 0.02 / wall;
    let mut cpu = [f64::NAN; 5];
    if let Some(s) = sim_cpu {
        cpu = [s * 1e3 / steps, 0.0, 0.0, 0.0, 0.0];
        for ((k, b), a) in kinds.iter().zip(&before).zip(&after) {
            if let (Some(b), Some(a)) = (b, a) {
                let slot = match *k {
                    "density" => 1,
                    "controller" => 2,
                    _ => 3,
                };
                cpu[slot] += (a - b) * 1e3 / steps;
            }
        }
        cpu[4] = cpu[..4].iter().sum();
    }
    Some(LockstepRun { factor, cpu })
}

fn lockstep_processes(duration: f64, repeats: usize) {
    let variants: [(&str, &[&str]); 2] =
        [("/clock every step", &[]), ("--clock-every 5 (the paper launch specs)", &["--clock-every", "5"])];
    for (vi, (label, extra)) in variants.iter().enumerate() {
        println!("[lockstep, 11 processes, {duration} s of sim, {label}]");
        let mut runs = Vec::new();
        for r in 0..repeats {
            let domain = 40 + (vi * repeats + r) as u16 % 10;
            if let Some(run) = lockstep_once(domain, duration, extra) {
                println!(
                    "    run {}: {:5.2}× real time; CPU ms/step: swarm_sim {:.2}, density servers {:.2}, controllers {:.2}, \
                     allocator {:.2}, total {:.2}",
                    r + 1,
                    run.factor,
                    run.cpu[0],
                    run.cpu[1],
                    run.cpu[2],
                    run.cpu[3],
                    run.cpu[4]
                );
                runs.push(run);
            }
        }
        println!(
            "    median of {}: {:.2}× real time, {:.2} ms CPU per step",
            runs.len(),
            median(runs.iter().map(|r| r.factor).collect()),
            median(runs.iter().map(|r| r.cpu[4]).collect())
        );
    }
}

async fn realtime_in_process_sim(
    domain: u16,
    duration: f64,
    clock_every: u64,
    sync: SyncPolicy,
) -> (Vec<Vec<Duration>>, u64, u64) {
    realtime_run(domain, duration, clock_every, sync, 0, None).await
}

/// Publishes `rate` samples per second on `/robot_1/cmd_vel` from its own participant (on its own
/// thread) until `stop` is set: half stamped at the latest step, half at a stamp that is no step.
fn flooder(domain: u16, rate: usize, stop: Arc<std::sync::atomic::AtomicBool>) -> std::thread::JoinHandle<u64> {
    use coverage_msgs::builtin_interfaces::Time;
    use coverage_msgs::geometry_msgs::TwistStamped;
    use coverage_nodes::conv::twist_stamped;
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(async move {
            let ctx = coverage_nodes::ros::context(domain).unwrap();
            let mut node = coverage_nodes::ros::RosNode::new(&ctx, "/", "bench_flooder").unwrap();
            let q = coverage_nodes::topics::qos_of(coverage_nodes::topics::POSES, 1);
            let p = node.publisher::<TwistStamped>(&coverage_nodes::topics::cmd_vel(1), &q).unwrap();
            let burst = (rate / 100).max(1);
            let mut tick = tokio::time::interval(Duration::from_millis(10));
            let mut sent = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                tick.tick().await;
                for b in 0..burst {
                    let stamp =
                        if b % 2 == 0 { Time::new(0, 20_000_000 * (sent as u32 % 1000)) } else { Time::new(0, 7) };
                    let _ = p.publish(twist_stamped(coverage_core::geom::v2(1.0, 1.0), stamp));
                    sent += 1;
                }
            }
            drop(p);
            node.shutdown().await;
            sent
        })
    })
}

async fn realtime_run(
    domain: u16,
    duration: f64,
    clock_every: u64,
    sync: SyncPolicy,
    flood_rate: usize,
    ks: Option<&std::path::Path>,
) -> (Vec<Vec<Duration>>, u64, u64) {
    let kids = others_secured(domain, 3, 6, sync, ks);
    let stop_flood = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flood = (flood_rate > 0).then(|| flooder(domain, flood_rate, stop_flood.clone()));
    let ctx = match ks {
        None => coverage_nodes::ros::context(domain).unwrap(),
        Some(ks) => coverage_nodes::ros::secure_context(
            domain,
            "/swarm_sim",
            &coverage_nodes::keystore::enclave_dir(ks, "/swarm_sim"),
        )
        .unwrap(),
    };
    let opts = SimOptions { mode: Mode::Realtime, duration_s: duration, clock_every, ..SimOptions::default() };
    let out = run_swarm_sim(&ctx, opts, std::future::pending()).await.unwrap();
    stop_flood.store(true, std::sync::atomic::Ordering::Relaxed);
    if let Some(f) = flood {
        let sent = f.join().unwrap_or(0);
        println!("      flood: {sent} samples in {duration} s sent; swarm_sim dropped {} as foreign", out.foreign_cmds);
    }
    stop(kids);
    drop(ctx);
    (out.latencies, out.missed_ticks, out.steps)
}

/// Part 2b: robots 2–6's latency with and without a flood on robot 1's topic, A/B interleaved.
fn flood(rt: &tokio::runtime::Runtime, duration: f64, pairs: usize, rate: usize) {
    println!("[flood: real-time 50 Hz, {duration} s, {rate} samples/s on /robot_1/cmd_vel; robots 2-6 pose→cmd_vel]");
    let others_ms = |lat: &[Vec<Duration>]| -> (f64, f64) {
        let mut all: Vec<Duration> = lat.iter().skip(1).flatten().copied().collect();
        (pct(&mut all, 0.5).as_secs_f64() * 1e3, pct(&mut all, 0.99).as_secs_f64() * 1e3)
    };
    let (mut r50, mut r99) = (Vec::new(), Vec::new());
    for p in 0..pairs {
        let mut res = [(0.0, 0.0, 0u64); 2];
        let order = if p % 2 == 0 { [0usize, 1] } else { [1, 0] };
        for (k, &flooded) in order.iter().enumerate() {
            let domain = 54 + ((2 * p + k) % 4) as u16;
            let (lat, missed, _) = rt.block_on(realtime_run(
                domain,
                duration,
                1,
                SyncPolicy::Step,
                if flooded == 1 { rate } else { 0 },
                None,
            ));
            let (a, b) = others_ms(&lat);
            res[flooded] = (a, b, missed);
        }
        let ((a50, a99, am), (b50, b99, bm)) = (res[0], res[1]);
        println!(
            "    pair {}: unflooded p50 {a50:.2} ms p99 {a99:.2} ms (missed {am}); flooded p50 {b50:.2} ms p99 {b99:.2} ms \
             (missed {bm}); ratio p50 {:.2}, p99 {:.2}",
            p + 1,
            b50 / a50.max(1e-9),
            b99 / a99.max(1e-9)
        );
        r50.push(b50 / a50.max(1e-9));
        r99.push(b99 / a99.max(1e-9));
    }
    println!("    median ratio flooded/unflooded over {pairs} pairs: p50 {:.2}, p99 {:.2}", median(r50), median(r99));
}

fn realtime(rt: &tokio::runtime::Runtime, duration: f64, repeats: usize, clock_every: u64, sync: SyncPolicy) {
    println!(
        "[real-time 50 Hz, {duration} s, nodes as processes, sim in-process, /clock every {clock_every} steps, \
         controllers --sync {}]",
        sync_name(sync)
    );
    let mut p99s = Vec::new();
    let mut p50s = Vec::new();
    // Each run on its own domain (no stale endpoints of the previous run): 50–53, 44–47.
    let base = if sync == SyncPolicy::Latest { 44 } else { 50 };
    for r in 0..repeats {
        let domain = base + (r % 4) as u16;
        let (lat, missed, steps) = rt.block_on(realtime_in_process_sim(domain, duration, clock_every, sync));
        let per: Vec<String> = lat
            .iter()
            .map(|l| {
                let mut l = l.clone();
                format!("{:.2}/{:.2}", pct(&mut l, 0.5).as_secs_f64() * 1e3, pct(&mut l, 0.99).as_secs_f64() * 1e3)
            })
            .collect();
        if std::env::var("BENCH_REALTIME_SLOWEST").is_ok() {
            // The 25 slowest steps (index in the run: the latest robot's latency), to see whether
            // the tail is periodic (statuses, /clock) or spread.
            let m = lat.iter().map(|l| l.len()).min().unwrap_or(0);
            let per_step: Vec<f64> =
                (0..m).map(|i| lat.iter().map(|l| l[i].as_secs_f64() * 1e3).fold(0.0, f64::max)).collect();
            let mut idx: Vec<usize> = (0..m).collect();
            idx.sort_by(|a, b| per_step[*b].partial_cmp(&per_step[*a]).unwrap());
            let top: Vec<String> = idx.iter().take(25).map(|&i| format!("{i}:{:.2}", per_step[i])).collect();
            println!("    slowest steps (index:ms): {}", top.join(" "));
        }
        let mut all: Vec<Duration> = lat.iter().flatten().copied().collect();
        let (p50, p99) = (pct(&mut all, 0.5).as_secs_f64() * 1e3, pct(&mut all, 0.99).as_secs_f64() * 1e3);
        println!(
            "    run {}: {steps} steps, missed ticks {missed}; pose→cmd_vel all robots p50 {p50:.2} ms, p99 {p99:.2} ms; \
             per robot p50/p99 ms: {}",
            r + 1,
            per.join(" ")
        );
        p50s.push(p50);
        p99s.push(p99);
    }
    println!("    median of {}: p50 {:.2} ms, p99 {:.2} ms", p99s.len(), median(p50s), median(p99s));
}

/// Part "security": plain and secured (every node with its enclave; the governance encrypts
/// every topic's submessages and data) interleaved in one run, `repeats` pairs each: lockstep
/// real-time factor (11 processes, `--clock-every 5` as the paper specs) and real-time 50 Hz
/// pose → cmd_vel p99 (controllers `--sync step`). DDS domains 36–39.
fn security(rt: &tokio::runtime::Runtime, lockstep_s: f64, realtime_s: f64, repeats: usize) {
    if !coverage_nodes::security::BUILT_WITH_SECURITY {
        println!("[security] this bench was built without `--features security`: skipped");
        return;
    }
    let dir = std::env::temp_dir().join(format!("coverage-swarm-bench-keystore-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = coverage_nodes::keystore::Keystore::new(&dir).create_swarm(6, 3, Default::default()) {
        println!("[security] keystore: {e}");
        return;
    }
    println!(
        "[security, lockstep, 11 processes, {lockstep_s} s of sim, --clock-every 5; plain and secured interleaved]"
    );
    let (mut plain, mut secured) = (Vec::new(), Vec::new());
    for r in 0..repeats {
        for (label, ks, v) in [("plain  ", None, &mut plain), ("secured", Some(dir.as_path()), &mut secured)] {
            let domain = 36 + (r % 2) as u16 * 2 + ks.is_some() as u16;
            match lockstep_once_secured(domain, lockstep_s, &["--clock-every", "5"], ks) {
                Some(run) => {
                    println!(
                        "    run {} {label}: {:5.2}× real time, {:.2} ms CPU per step",
                        r + 1,
                        run.factor,
                        run.cpu[4]
                    );
                    v.push(run.factor);
                }
                None => println!("    run {} {label}: failed", r + 1),
            }
        }
    }
    println!(
        "    median of {}/{}: plain {:.2}× real time, secured {:.2}× real time",
        plain.len(),
        secured.len(),
        median(plain),
        median(secured)
    );
    println!(
        "[security, real-time 50 Hz, {realtime_s} s, nodes as processes, sim in-process, --sync step; interleaved]"
    );
    let (mut plain, mut secured) = (Vec::new(), Vec::new());
    for r in 0..repeats {
        for (label, ks, v) in [("plain  ", None, &mut plain), ("secured", Some(dir.as_path()), &mut secured)] {
            let domain = 36 + (r % 2) as u16 * 2 + ks.is_some() as u16;
            let (lat, missed, steps) = rt.block_on(realtime_run(domain, realtime_s, 1, SyncPolicy::Step, 0, ks));
            let mut all: Vec<Duration> = lat.iter().flatten().copied().collect();
            let (p50, p99) = (pct(&mut all, 0.5).as_secs_f64() * 1e3, pct(&mut all, 0.99).as_secs_f64() * 1e3);
            println!("    run {} {label}: {steps} steps, missed ticks {missed}; pose→cmd_vel p50 {p50:.2} ms, p99 {p99:.2} ms", r + 1);
            v.push(p99);
        }
    }
    println!(
        "    median p99 of {}/{}: plain {:.2} ms, secured {:.2} ms",
        plain.len(),
        secured.len(),
        median(plain),
        median(secured)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `participants` Contexts (DDS participants, each with its own event-loop thread) in this
/// process; the sim uses the first, node k the (k mod participants)-th.
async fn scale(
    n: usize,
    duration: f64,
    participants: usize,
    clock_every: u64,
    sync: SyncPolicy,
) -> Result<(Duration, Duration, u64, u64), String> {
    let domain = 54 + (n % 6) as u16;
    let mut cfg = coverage_nodes::plan::load_config(std::path::Path::new(&config_path())).unwrap();
    cfg.robot_sets.get_mut("heterogeneous").unwrap().radii_m = vec![1.0; n];
    cfg.field.max_m = [39.5, 39.5];
    let l = (n / 10).max(1);
    let sel = Selection::new(cfg, SCENARIO, Some(l), 0).unwrap();
    let plan = Arc::new(sel.prepare().unwrap());
    let ctxs: Vec<_> = (0..participants.max(1)).map(|_| coverage_nodes::ros::context(domain).unwrap()).collect();
    let ctx_of = |k: usize| ctxs[k % ctxs.len()].clone();
    let ctx = ctx_of(0);
    let (tx, _) = tokio::sync::watch::channel(false);
    let sig = |tx: &tokio::sync::watch::Sender<bool>| {
        let mut rx = tx.subscribe();
        async move {
            let _ = rx.wait_for(|v| *v).await;
        }
    };
    let mut tasks = Vec::new();
    {
        let (c, p, s) = (ctx_of(1), plan.clone(), sig(&tx));
        tasks.push(tokio::spawn(async move {
            if let Err(e) = coverage_nodes::allocator::run_task_allocator(&c, &p, Default::default(), s).await {
                println!("    task_allocator failed: {e}");
            }
        }));
    }
    for j in 1..=l {
        let (c, s) = (ctx_of(1 + j), sig(&tx));
        tasks.push(tokio::spawn(async move {
            let o = coverage_nodes::density_server::DensityOptions { region: j, ..Default::default() };
            if let Err(e) = coverage_nodes::density_server::run_density_server(&c, o, s).await {
                println!("    density_server {j} failed: {e}");
            }
        }));
    }
    for i in 1..=n {
        let (c, s) = (ctx_of(1 + l + i), sig(&tx));
        tasks.push(tokio::spawn(async move {
            let mut o = coverage_nodes::controller::ControllerOptions::new(i, Duration::from_millis(500));
            if sync == SyncPolicy::Latest {
                (o.sync, o.pose_source) = (SyncPolicy::Latest, PoseSource::Swarm);
            }
            if let Err(e) = coverage_nodes::controller::run_coverage_controller(&c, o, s).await {
                println!("    coverage_controller {i} failed: {e}");
            }
        }));
    }
    let opts = SimOptions { mode: Mode::Realtime, duration_s: duration, clock_every, ..SimOptions::default() };
    let (cpu0, t0) = (cpu_s(std::process::id()), std::time::Instant::now());
    let out = run_swarm_sim(&ctx, opts, std::future::pending()).await;
    if let (Some(a), Some(b)) = (cpu0, cpu_s(std::process::id())) {
        println!(
            "    (n = {n}: this process used {:.0} % CPU during the run)",
            (b - a) / t0.elapsed().as_secs_f64() * 100.0
        );
    }
    let _ = tx.send(true);
    for t in tasks {
        let _ = t.await;
    }
    let out = out.map_err(|e| e.to_string())?;
    let mut all: Vec<Duration> = out.latencies.iter().flatten().copied().collect();
    let p50 = pct(&mut all, 0.5);
    let p99 = pct(&mut all, 0.99);
    drop((ctx, ctxs));
    Ok((p50, p99, out.missed_ticks, out.steps))
}

/// The machine's speed now: the headless 6-robot paper run (the same core, no DDS), best of 3.
/// The shared 2-core VM's speed varies by ~3× over hours (31 µs per step idle); printing this
/// beside every DDS figure says which speed it was measured at.
fn reference_speed() {
    let cfg = match coverage_core::config::Config::load(std::path::Path::new(&config_path())) {
        Ok(c) => c,
        Err(e) => return println!("[reference] config: {e}"),
    };
    let sc = match coverage_core::experiment::prepare(&cfg, SCENARIO, &[3]) {
        Ok(s) => s,
        Err(e) => return println!("[reference] scenario: {e}"),
    };
    let mut best = f64::INFINITY;
    for s in 0..3 {
        let t0 = std::time::Instant::now();
        std::hint::black_box(coverage_core::experiment::run_one(&cfg, &sc, 3, s, 120.0));
        best = best.min(t0.elapsed().as_secs_f64());
    }
    let steps = cfg.simulation.steps() as f64;
    println!(
        "[reference] headless 6-robot paper run, no DDS: {:.1} µs per step ({:.0}× real time on one core; 31 µs on the idle machine)",
        best / steps * 1e6,
        120.0 / best
    );
}

/// The machine's wake-up speed now, which the DDS figures follow more closely than the compute
/// reference: a UDP ping-pong on loopback between two threads (each blocked in `recv`, as a
/// node's event loop is), one-way time = round trip / 2. Back to back (the vCPUs stay awake, as
/// in lockstep) and with 20 ms between pings (the vCPUs halt between them, as between 50 Hz ticks).
fn reference_wakeup() {
    use std::net::UdpSocket;
    let run = || -> std::io::Result<(f64, f64, f64)> {
        let a = UdpSocket::bind("127.0.0.1:0")?;
        let b = UdpSocket::bind("127.0.0.1:0")?;
        a.connect(b.local_addr()?)?;
        b.connect(a.local_addr()?)?;
        let echo = std::thread::spawn(move || {
            let mut buf = [0u8; 64];
            while let Ok(n) = b.recv(&mut buf) {
                if n == 0 || b.send(&buf[..n]).is_err() {
                    break;
                }
            }
        });
        let mut buf = [0u8; 64];
        let mut one_way = |gap: Duration, count: usize| -> std::io::Result<Vec<f64>> {
            let mut v = Vec::with_capacity(count);
            for _ in 0..count {
                if !gap.is_zero() {
                    std::thread::sleep(gap);
                }
                let t0 = std::time::Instant::now();
                a.send(&[1u8; 32])?;
                a.recv(&mut buf)?;
                v.push(t0.elapsed().as_secs_f64() * 1e6 / 2.0);
            }
            v.sort_by(f64::total_cmp);
            Ok(v)
        };
        let warm = one_way(Duration::ZERO, 5000)?;
        let cold = one_way(Duration::from_millis(20), 100)?;
        a.send(&[])?; // an empty datagram stops the echo thread
        let _ = echo.join();
        Ok((warm[warm.len() / 2], cold[cold.len() / 2], cold[cold.len() * 99 / 100]))
    };
    match run() {
        Ok((w, c50, c99)) => println!(
            "[reference] UDP loopback wake-up, one way: back to back p50 {w:.1} µs; 20 ms apart p50 {c50:.1} µs, p99 {c99:.1} µs"
        ),
        Err(e) => println!("[reference] UDP wake-up probe: {e}"),
    }
}

fn main() {
    if !bench_requested() {
        return;
    }
    coverage_nodes::cli::init_logging();
    reference_speed();
    reference_wakeup();
    let parts: String = env_or("BENCH_PARTS", "lockstep,realtime,scale".to_string());
    let repeats: usize = env_or("BENCH_REPEATS", 3usize).max(1);
    if parts.contains("lockstep") {
        lockstep_processes(env_or("BENCH_LOCKSTEP_S", 120.0), repeats);
    }
    if parts.contains("realtime") {
        // The sim on one thread, as the swarm_sim binary runs it (`bin_support::main_with`).
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        let syncs: String = env_or("BENCH_REALTIME_SYNC", "step,latest".to_string());
        for sync in syncs.split(',').filter_map(|s| parse_sync(s.trim())) {
            let clock_every = env_or("BENCH_REALTIME_CLOCK_EVERY", 1u64).max(1);
            realtime(&rt, env_or("BENCH_REALTIME_S", 10.0), repeats, clock_every, sync);
        }
    }
    if parts.contains("security") {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        security(&rt, env_or("BENCH_LOCKSTEP_S", 120.0), env_or("BENCH_REALTIME_S", 10.0), repeats);
    }
    if parts.contains("flood") {
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        flood(&rt, env_or("BENCH_REALTIME_S", 10.0), repeats, env_or("BENCH_FLOOD_RATE", 5000usize));
    }
    if parts.contains("scale") {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
        let ns: String = env_or("BENCH_SCALE_N", "10,25,50,75,100".to_string());
        let participants: usize = env_or("BENCH_SCALE_PARTICIPANTS", 4);
        let clock_every: u64 = env_or("BENCH_SCALE_CLOCK_EVERY", 1);
        let sync = parse_sync(&env_or("BENCH_SCALE_SYNC", "step".to_string())).unwrap_or(SyncPolicy::Step);
        let sync_name = sync_name(sync);
        for n in ns.split(',').filter_map(|s| s.trim().parse::<usize>().ok()) {
            let (p50, p99, missed, steps) = match rt.block_on(scale(n, 6.0, participants, clock_every, sync)) {
                Ok(r) => r,
                Err(e) => {
                    println!(
                        "[scale, one process, {participants} participants, --sync {sync_name}] n = {n:3}: failed: {e}"
                    );
                    break;
                }
            };
            let ok = p99 < Duration::from_millis(20) && missed * 100 <= steps;
            println!(
                "[scale, one process, {participants} participants, --sync {sync_name}] n = {n:3}: p50 {:.3} ms, p99 {:.3} ms, missed ticks {missed}/{steps} → {}",
                p50.as_secs_f64() * 1e3,
                p99.as_secs_f64() * 1e3,
                if ok { "sustains 50 Hz" } else { "does NOT sustain 50 Hz" }
            );
        }
    }
}
