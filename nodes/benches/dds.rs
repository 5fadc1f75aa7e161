//! DDS benchmarks (prints figures; not a timed test). Run: `cargo bench -p coverage-nodes`.
//!
//! 1. Lockstep, every node a separate process (the release binaries), 6-robot paper scenario
//!    (clustered-heterogeneous, ℓ = 3): real-time factor = sim seconds / wall seconds of swarm_sim.
//! 2. Real-time 50 Hz: swarm_sim in this process, the other nodes as separate processes:
//!    pose → cmd_vel latency per robot (p50/p99), missed ticks.
//! 3. Scale: every node in this process (one shared participant), n robots at 50 Hz: the largest
//!    n whose p99 latency stays below one period (20 ms) with ≤ 1 % missed ticks.

use coverage_nodes::plan::Selection;
use coverage_nodes::sim::{run_swarm_sim, Mode, SimOptions};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

const SCENARIO: &str = "clustered-heterogeneous";

fn config_path() -> String {
    format!("{}/../config/paper.yaml", env!("CARGO_MANIFEST_DIR"))
}

fn spawn(exe: &str, args: &[String], domain: u16) -> Child {
    Command::new(exe)
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn node")
}

fn others(domain: u16, l: usize, n: usize) -> Vec<Child> {
    let sel = |extra: &[&str]| {
        let mut v: Vec<String> = ["--config", &config_path(), "--scenario", SCENARIO, "--regions", &l.to_string()]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let mut c = vec![spawn(env!("CARGO_BIN_EXE_task_allocator"), &sel(&[]), domain)];
    for j in 1..=l {
        c.push(spawn(env!("CARGO_BIN_EXE_density_server"), &sel(&["--region", &j.to_string()]), domain));
    }
    for i in 1..=n {
        c.push(spawn(env!("CARGO_BIN_EXE_coverage_controller"), &sel(&["--robot", &i.to_string()]), domain));
    }
    c
}

fn stop(children: Vec<Child>) {
    for mut c in children {
        let _ = Command::new("kill").arg("-TERM").arg(c.id().to_string()).status();
        let _ = c.wait();
    }
}

fn pct(v: &mut [Duration], p: f64) -> Duration {
    if v.is_empty() {
        return Duration::ZERO;
    }
    v.sort();
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn lockstep_processes(duration: f64) {
    let domain = 150;
    let mut kids = others(domain, 3, 6);
    let args: Vec<String> = [
        "--config",
        &config_path(),
        "--scenario",
        SCENARIO,
        "--regions",
        "3",
        "--duration",
        &duration.to_string(),
        "--quiet",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let t0 = Instant::now();
    let status = Command::new(env!("CARGO_BIN_EXE_swarm_sim"))
        .args(&args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RUST_LOG", "info")
        .stderr(Stdio::piped())
        .output()
        .expect("swarm_sim");
    let wall = t0.elapsed().as_secs_f64();
    kids.push(spawn("true", &[], domain));
    stop(kids);
    let err = String::from_utf8_lossy(&status.stderr);
    let summary = err.lines().rfind(|l| l.contains("steps in")).unwrap_or("").to_owned();
    println!(
        "[lockstep, 11 processes] {duration} s of sim: swarm_sim exit {:?}, process wall {wall:.2} s",
        status.status.code()
    );
    println!("    {summary}");
}

async fn realtime_in_process_sim(duration: f64) {
    let domain = 151;
    let kids = others(domain, 3, 6);
    let sel = Selection::load(&coverage_nodes::cli::ScenarioArgs {
        config: config_path().into(),
        scenario: SCENARIO.into(),
        regions: Some(3),
        start: 0,
    })
    .unwrap();
    let plan = sel.prepare().unwrap();
    let ctx = coverage_nodes::ros::context(domain).unwrap();
    let opts = SimOptions { mode: Mode::Realtime, duration_s: Some(duration), ..SimOptions::default() };
    let out = run_swarm_sim(&ctx, &plan, opts, std::future::pending()).await.unwrap();
    stop(kids);
    println!(
        "[real-time 50 Hz, nodes as processes, sim in-process] {} steps, missed ticks {}",
        out.steps, out.missed_ticks
    );
    for (i, l) in out.latencies.iter().enumerate() {
        let mut l = l.clone();
        let n = l.len();
        println!(
            "    robot {}: pose→cmd_vel p50 {:.3} ms, p99 {:.3} ms ({n} samples)",
            i + 1,
            pct(&mut l, 0.5).as_secs_f64() * 1e3,
            pct(&mut l, 0.99).as_secs_f64() * 1e3
        );
    }
    drop(ctx);
}

async fn scale(n: usize, duration: f64) -> Result<(Duration, Duration, u64, u64), String> {
    let domain = 152 + (n % 60) as u16;
    let mut cfg = coverage_nodes::plan::load_config(std::path::Path::new(&config_path())).unwrap();
    cfg.robot_sets.get_mut("heterogeneous").unwrap().radii_m = vec![1.0; n];
    cfg.field.max_m = [39.5, 39.5];
    let l = (n / 10).max(1);
    let sel = Selection::new(cfg, SCENARIO, Some(l), 0).unwrap();
    let plan = Arc::new(sel.prepare().unwrap());
    let ctx = coverage_nodes::ros::context(domain).unwrap();
    let (tx, _) = tokio::sync::watch::channel(false);
    let sig = |tx: &tokio::sync::watch::Sender<bool>| {
        let mut rx = tx.subscribe();
        async move {
            let _ = rx.wait_for(|v| *v).await;
        }
    };
    let mut tasks = Vec::new();
    {
        let (c, p, s) = (ctx.clone(), plan.clone(), sig(&tx));
        tasks.push(tokio::spawn(async move {
            let _ = coverage_nodes::allocator::run_task_allocator(&c, &p, Default::default(), s).await;
        }));
    }
    for j in 1..=l {
        let (c, p, s) = (ctx.clone(), plan.clone(), sig(&tx));
        tasks.push(tokio::spawn(async move {
            let o = coverage_nodes::density_server::DensityOptions { region: j, ..Default::default() };
            let _ = coverage_nodes::density_server::run_density_server(&c, &p, o, s).await;
        }));
    }
    for i in 1..=n {
        let (c, p, s) = (ctx.clone(), plan.clone(), sig(&tx));
        tasks.push(tokio::spawn(async move {
            let o = coverage_nodes::controller::ControllerOptions::new(i, Duration::from_millis(500));
            let _ = coverage_nodes::controller::run_coverage_controller(&c, &p.selection, o, s).await;
        }));
    }
    let opts = SimOptions { mode: Mode::Realtime, duration_s: Some(duration), ..SimOptions::default() };
    let out = run_swarm_sim(&ctx, &plan, opts, std::future::pending()).await;
    let _ = tx.send(true);
    for t in tasks {
        let _ = t.await;
    }
    let out = out.map_err(|e| e.to_string())?;
    let mut all: Vec<Duration> = out.latencies.iter().flatten().copied().collect();
    let p50 = pct(&mut all, 0.5);
    let p99 = pct(&mut all, 0.99);
    drop(ctx);
    Ok((p50, p99, out.missed_ticks, out.steps))
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --all-targets` runs this binary without it.
    if !std::env::args().any(|a| a == "--bench") {
        println!("figures are printed by `cargo bench` only (no --bench argument: nothing to do)");
        return;
    }
    if std::env::args().any(|a| a == "--list") {
        return; // cargo's bench discovery
    }
    let lockstep_s: f64 = std::env::var("BENCH_LOCKSTEP_S").ok().and_then(|v| v.parse().ok()).unwrap_or(120.0);
    lockstep_processes(lockstep_s);
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(realtime_in_process_sim(10.0));
    for n in [10usize, 25, 50, 75, 100] {
        let (p50, p99, missed, steps) = match rt.block_on(scale(n, 6.0)) {
            Ok(r) => r,
            Err(e) => {
                println!("[scale, all in one process] n = {n:3}: failed: {e}");
                break;
            }
        };
        let ok = p99 < Duration::from_millis(20) && missed * 100 <= steps;
        println!(
            "[scale, all in one process] n = {n:3}: p50 {:.3} ms, p99 {:.3} ms, missed ticks {missed}/{steps} → {}",
            p50.as_secs_f64() * 1e3,
            p99.as_secs_f64() * 1e3,
            if ok { "sustains 50 Hz" } else { "does NOT sustain 50 Hz" }
        );
    }
}
