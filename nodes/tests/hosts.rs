//! Across hosts: `scripts/hosts.sh` puts the ground nodes and each robot's controller in their own
//! network namespaces on a bridge, with packet loss, link cuts and node kills. Needs root, `ip`
//! and `nft` (`.ci/run` installs nftables). The runs are serialised (one harness at a time).
//!
//! Properties: lockstep over hosts equals the headless run at 0, 5 and 20 % loss, also with
//! unicast-only discovery (static peers); nothing is lost from the run record; in real time a cut
//! robot is at zero velocity within the staleness limit while the others keep moving, min
//! distance ≥ D, and it resumes after the link returns without a restart, as does a killed and
//! restarted controller; a lockstep run whose controller died or whose density server is
//! stopped fails within the lockstep timeout naming the node.

mod common;

use coverage_core::experiment::run_one;
use coverage_core::record::RunRecord;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

struct Run {
    code: Option<i32>,
    dir: PathBuf,
    wall: Duration,
}

impl Run {
    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(format!("{name}.log"))).unwrap_or_default()
    }
    fn record(&self) -> RunRecord {
        let s = std::fs::read_to_string(self.dir.join("record.jsonl"))
            .unwrap_or_else(|e| panic!("no record in {}: {e}\n{}", self.dir.display(), self.log("swarm_sim")));
        serde_json::from_str(s.trim()).expect("record")
    }
    /// Wall time (s since the epoch) of the first event line containing `what`.
    fn event(&self, what: &str) -> f64 {
        let s = self.log("events");
        let line = s.lines().find(|l| l.contains(what)).unwrap_or_else(|| panic!("no event '{what}' in\n{s}"));
        line.split_whitespace().next().unwrap().parse().unwrap()
    }
}

/// config/paper.yaml recording ζ at every step (as `common::config`), for the headless comparison.
fn every_step_config() -> String {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let s = std::fs::read_to_string(root.join("config/paper.yaml")).unwrap();
    assert!(s.contains("record_interval_s: 0.1"), "config/paper.yaml changed: adapt this test");
    let p = std::env::temp_dir().join(format!("coverage-hosts-{}-paper.yaml", std::process::id()));
    std::fs::write(&p, s.replace("record_interval_s: 0.1", "record_interval_s: 0.02")).unwrap();
    p.display().to_string()
}

/// Runs the harness with `args`; its files go to a fresh directory.
fn harness(tag: &str, args: &[&str]) -> Run {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let bin = Path::new(env!("CARGO_BIN_EXE_swarm_sim")).parent().unwrap().to_path_buf();
    let dir = std::env::temp_dir().join(format!("coverage-hosts-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let t0 = Instant::now();
    let st = Command::new("bash")
        .arg(root.join("scripts/hosts.sh"))
        .args(["--bin", bin.to_str().unwrap(), "--robots", "6", "--out", dir.to_str().unwrap()])
        .args(["--prefix", &format!("ht{}{tag}", std::process::id())])
        .args(args)
        .current_dir(&root)
        .status()
        .expect("bash scripts/hosts.sh");
    Run { code: st.code(), dir, wall: t0.elapsed() }
}

fn requirements() {
    let root = Command::new("id").arg("-u").output().is_ok_and(|o| o.stdout.starts_with(b"0\n"));
    assert!(root, "the multi-host tests need root (network namespaces); CI runs as root");
    let nft = Command::new("nft").arg("--version").output().is_ok_and(|o| o.status.success());
    assert!(nft, "the multi-host tests need nft: apt-get install nftables (.ci/run does)");
}

/// The whole record equals the headless one (every step recorded) but for engine and wall time.
fn assert_equals_headless(r: &RunRecord, duration: f64, what: &str) {
    let cfg = common::config(duration);
    let plan = common::plan(cfg.clone(), 3, 0);
    let reference = run_one(&cfg, &plan.prepared, 3, 0, duration);
    assert_eq!(r.samples.t_s, reference.samples.t_s, "{what}: every step recorded once, in order");
    let mut same = r.clone();
    same.engine = reference.engine.clone();
    same.wall_time_s = reference.wall_time_s;
    assert!(same == reference, "{what}: the run differs from the headless one");
}

/// Every step 0..=steps recorded once, in order.
fn assert_nothing_lost(r: &RunRecord, dt: f64, steps: usize) {
    assert_eq!(r.samples.t_s.len(), steps + 1, "one sample per step");
    for (k, t) in r.samples.t_s.iter().enumerate() {
        assert!((t - k as f64 * dt).abs() < 1e-9, "sample {k} at t = {t}");
    }
}

#[test]
fn lockstep_over_hosts_equals_the_headless_run_at_0_5_and_20_percent_loss() {
    requirements();
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let duration = 4.0;
    let mut figures = Vec::new();
    for loss in ["0", "5", "20"] {
        let cfg = every_step_config();
        let run = harness(
            &format!("ls{loss}"),
            &["--config", &cfg, "--mode", "lockstep", "--duration-s", "4", "--loss", loss],
        );
        assert_eq!(run.code, Some(0), "loss {loss} %: swarm_sim failed:\n{}", run.log("swarm_sim"));
        let r = run.record();
        assert_equals_headless(&r, duration, &format!("loss {loss} %"));
        figures.push(format!("{loss} %: {:.2}× real time ({:.1} s wall)", duration / r.wall_time_s, r.wall_time_s));
    }
    eprintln!("lockstep over 7 hosts, {duration} s simulated, loss on every robot link: {}", figures.join("; "));
}

#[test]
fn unicast_only_discovery_with_static_peers_gives_the_headless_run() {
    requirements();
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = every_step_config();
    let run = harness("uc", &["--config", &cfg, "--mode", "lockstep", "--duration-s", "1", "--discovery", "unicast"]);
    assert_eq!(run.code, Some(0), "swarm_sim failed:\n{}", run.log("swarm_sim"));
    assert_equals_headless(&run.record(), 1.0, "unicast discovery");
    assert!(run.log("coverage_controller_3").contains("static discovery peers"), "the peers were used");
    // The control: multicast dropped and no peers: nothing is discovered, the start-up fails.
    let none = harness(
        "nd",
        &[
            "--config",
            &cfg,
            "--mode",
            "lockstep",
            "--duration-s",
            "1",
            "--discovery",
            "none",
            "--startup-timeout-s",
            "5",
        ],
    );
    assert_eq!(none.code, Some(1), "without peers or multicast nobody should be found");
    assert!(none.log("swarm_sim").contains("start-up: no answer to step 0"), "{}", none.log("swarm_sim"));
}

/// `[2026-12-18T02:54:30.123Z INFO …] text` → seconds since the epoch.
fn log_time(line: &str) -> Option<f64> {
    let ts = line.strip_prefix('[')?.split_whitespace().next()?;
    let (date, time) = ts.trim_end_matches('Z').split_once('T')?;
    let d: Vec<i64> = date.split('-').map(|x| x.parse().ok()).collect::<Option<_>>()?;
    let (hms, frac) = time.split_once('.').unwrap_or((time, "0"));
    let t: Vec<i64> = hms.split(':').map(|x| x.parse().ok()).collect::<Option<_>>()?;
    // Days from the civil date (H. Hinnant's algorithm).
    let (y, m) = if d[1] <= 2 { (d[0] - 1, d[1] + 9) } else { (d[0], d[1] - 3) };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * m + 2) / 5 + d[2] - 1;
    let days = era * 146_097 + yoe * 365 + yoe / 4 - yoe / 100 + doy - 719_468;
    let secs = days * 86_400 + t[0] * 3600 + t[1] * 60 + t[2];
    Some(secs as f64 + format!("0.{frac}").parse::<f64>().ok()?)
}

#[test]
fn log_times_parse() {
    assert_eq!(log_time("[1970-01-02T00:00:01.500Z INFO x] y"), Some(86_401.5));
    assert_eq!(log_time("[2026-12-18T00:00:00.000Z INFO x] y"), Some(1_797_552_000.0));
}

/// Wall time of the first line of `log` containing `what`.
fn first(log: &str, what: &str) -> f64 {
    let l = log.lines().find(|l| l.contains(what)).unwrap_or_else(|| panic!("no '{what}' in\n{log}"));
    log_time(l).expect("timestamp")
}

#[test]
fn real_time_a_cut_robot_stops_the_others_go_on_and_it_resumes_as_does_a_restarted_controller() {
    requirements();
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (duration, dt, stale) = (16.0, 0.02, 0.5);
    let run = harness(
        "rt",
        &[
            "--mode",
            "realtime",
            "--every-step",
            "--duration-s",
            "16",
            "--stale-after-ms",
            "500",
            "--cut",
            "1@4+3",
            "--kill",
            "2@9+1",
        ],
    );
    let sim = run.log("swarm_sim");
    assert_eq!(run.code, Some(0), "swarm_sim failed:\n{sim}");
    let r = run.record();
    let steps = (duration / dt) as usize;
    assert_nothing_lost(&r, dt, steps);
    let d = common::config(1.0).control.cbf.collision_distance_m;
    assert!(r.min_distance_m >= d, "min distance {} < D = {d}", r.min_distance_m);

    // Wall time → step: real-time stepping starts with the log line below, at 50 Hz.
    let t_start = first(&sim, "real-time stepping");
    let step_at = |t: f64| (((t - t_start) / dt).max(0.0) as usize).min(steps);
    let moved = |i: usize, a: usize, b: usize| {
        (a..b)
            .map(|k| (r.samples.x[i][k + 1] - r.samples.x[i][k]).hypot(r.samples.y[i][k + 1] - r.samples.y[i][k]))
            .sum::<f64>()
    };

    // The cut: robot 1 at zero within the staleness limit (+ one period and the log's ms).
    let (cut, back) = (run.event("cut robot 1"), run.event("restore robot 1"));
    let timeout_after = |robot: usize, t0: f64| {
        let what = format!("robot {robot}: latest cmd_vel older than");
        sim.lines().filter(|l| l.contains(&what)).filter_map(log_time).find(|&t| t >= t0)
    };
    let zero = timeout_after(1, cut).expect("robot 1's command timed out after the cut");
    assert!(zero - cut <= stale + dt + 0.03, "robot 1 stopped {:.3} s after the cut", zero - cut);
    // The window ends half a second before the restore: sim steps may lag wall time.
    let (z, b) = (step_at(zero) + 2, step_at(back).saturating_sub(25));
    assert!(b > z + 50, "cut window {z}..{b}");
    assert_eq!(moved(0, z, b), 0.0, "robot 1 still while cut (steps {z}..{b})");
    for i in 2..6 {
        assert!(moved(i, z, b) > 0.0, "robot {} kept working while robot 1 was cut", i + 1);
    }
    // It resumes without a restart: its controller process is the one started first.
    let after = step_at(back + 1.0);
    assert!(moved(0, after, (after + 100).min(steps)) > 0.0, "robot 1 resumed after the link returned");
    assert!(!run.log("events").contains("restart robot 1"));

    // The killed controller: robot 2 stops, and moves again after the restart.
    let (kill, again) = (run.event("kill robot 2"), run.event("restart robot 2"));
    let zero2 = timeout_after(2, kill).expect("robot 2's command timed out after the kill");
    assert!(zero2 - kill <= stale + dt + 0.03, "robot 2 stopped {:.3} s after the kill", zero2 - kill);
    let a = step_at(again + 3.0);
    assert!(a + 25 < steps, "the run goes on after the restart");
    assert!(moved(1, a, (a + 100).min(steps)) > 0.0, "robot 2 moves again after its controller restarted");
}

#[test]
fn a_lockstep_run_whose_node_died_or_stopped_fails_in_bounded_time_naming_it() {
    requirements();
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let timeout = 3.0;
    for (tag, fault, node) in [
        ("kc", ["--kill", "2@2"], "robot_2/coverage_controller: no command for step"),
        ("sd", ["--stop-density", "1@2"], "region_1/density_server"),
    ] {
        let run = harness(
            tag,
            &[
                "--mode",
                "lockstep",
                "--duration-s",
                "600",
                "--lockstep-timeout-s",
                "3",
                "--remote",
                "1,2",
                fault[0],
                fault[1],
            ],
        );
        let sim = run.log("swarm_sim");
        assert_eq!(run.code, Some(1), "{tag}: swarm_sim should fail:\n{sim}");
        let t_fault = run.event(if tag == "kc" { "kill robot 2" } else { "stop region 1" });
        let t_fail = run.event("swarm_sim exited");
        assert!(sim.contains(node), "{tag}: the failure names {node}:\n{sim}");
        // Bounded: the timeout, one re-request period and the exit.
        assert!(t_fail - t_fault <= timeout + 2.0, "{tag}: failed {:.1} s after the fault", t_fail - t_fault);
        assert!(run.wall < Duration::from_secs(120));
    }
}
