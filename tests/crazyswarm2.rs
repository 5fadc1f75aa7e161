//! Flights in the loop: `swarm launch launch_specs/crazyswarm2.yaml` (task_allocator, density
//! servers, controllers, crazyflie_bridge) against Crazyswarm2's `crazyflie_sim`, whose robots run
//! the Crazyflie firmware's Mellinger controller through its Python bindings. The simulator runs
//! at about 0.2× real time with three robots, so each flight is short (8 s of coverage) and takes
//! 1.5–2 minutes of wall time.
//!
//! Needs the simulator: `CF_SIM_ENV` is the `env.sh` that `scripts/setup-crazyswarm2-sim.sh` prints
//! (scripts/test-all.sh builds it and runs these with `--ignored`). Every wait is on an event (a
//! log line, a process exit) under a bounded timeout.

use coverage_core::config::Config;
use coverage_core::experiment::{prepare, run_one};
use coverage_core::record::RunRecord;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A flight's whole wall time at most (the simulator at 0.2× real time: about 16 s of sim time).
const FLIGHT_LIMIT: Duration = Duration::from_secs(420);

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn sim_env() -> PathBuf {
    let p = std::env::var_os("CF_SIM_ENV").map(PathBuf::from).unwrap_or_else(|| {
        panic!("CF_SIM_ENV is not set: run `bash scripts/setup-crazyswarm2-sim.sh` and set CF_SIM_ENV to the env.sh it prints")
    });
    assert!(p.is_file(), "CF_SIM_ENV={}: no such file", p.display());
    p
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarm-cf-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A bash command with the simulator's environment.
fn in_sim_env(script: &str, domain: u32) -> Command {
    let mut c = Command::new("bash");
    c.arg("-c")
        .arg(format!(". {} && {script}", sim_env().display()))
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .current_dir(root());
    c
}

/// A child killed (its process group) when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        // SIGINT to the child's process group; SIGKILL if it has not exited 5 s later.
        let pgid = self.0.id() as i32;
        // SAFETY: kill(2) on the process group of a child we spawned with its own group.
        unsafe { libc::kill(-pgid, libc::SIGINT) };
        let (exited, wait) = mpsc::channel::<()>();
        let killer = std::thread::spawn(move || {
            if wait.recv_timeout(Duration::from_secs(5)).is_err() {
                // SAFETY: as above.
                unsafe { libc::kill(-pgid, libc::SIGKILL) };
            }
        });
        let _ = self.0.wait();
        let _ = exited.send(());
        let _ = killer.join();
    }
}

fn spawn_group(mut c: Command, log: &Path) -> Proc {
    use std::os::unix::process::CommandExt;
    let f = std::fs::File::create(log).unwrap();
    c.stdout(f.try_clone().unwrap()).stderr(f).stdin(Stdio::null()).process_group(0);
    Proc(c.spawn().expect("spawn"))
}

/// crazyflie_sim with the arena's three robots (config/crazyflies-arena.yaml).
fn start_sim(dir: &Path, domain: u32) -> Proc {
    let params = dir.join("params.yaml");
    let st = in_sim_env(
        &format!("python \"$CF_WORK/make_params.py\" {} --crazyflies config/crazyflies-arena.yaml", params.display()),
        domain,
    )
    .status()
    .unwrap();
    assert!(st.success(), "make_params.py failed");
    spawn_group(
        in_sim_env(
            &format!("exec python -u -m crazyflie_sim.crazyflie_server --ros-args --params-file {}", params.display()),
            domain,
        ),
        &dir.join("sim.log"),
    )
}

/// `swarm launch launch_specs/crazyswarm2.yaml ARGS` with its stderr lines sent to a channel.
struct Launch {
    child: Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Launch {
    fn start(args: &[String], domain: u32) -> Launch {
        use std::os::unix::process::CommandExt;
        let mut child = Command::new(env!("CARGO_BIN_EXE_swarm"))
            .arg("launch")
            .arg("launch_specs/crazyswarm2.yaml")
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env("RUST_LOG", "warn,coverage_nodes::bridge=info")
            .current_dir(root())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .expect("spawn swarm launch");
        let err = child.stderr.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(err).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        Launch { child, lines, seen: Vec::new() }
    }

    /// Waits (bounded) for a stderr line containing `s`.
    fn wait_for(&mut self, s: &str, limit: Duration) -> String {
        if let Some(l) = self.seen.iter().find(|l| l.contains(s)) {
            return l.clone();
        }
        let t0 = Instant::now();
        while let Some(left) = limit.checked_sub(t0.elapsed()) {
            match self.lines.recv_timeout(left) {
                Ok(l) => {
                    self.seen.push(l.clone());
                    if l.contains(s) {
                        return l;
                    }
                }
                Err(_) => break,
            }
        }
        panic!("no line with {s:?} within {limit:?}; seen:\n{}", self.seen.join("\n"))
    }

    /// The pid of a node the launcher started (`[launch] started [LABEL] pid N: …`).
    fn pid_of(&mut self, label: &str) -> i32 {
        let l = self.wait_for(&format!("started [{label}] pid "), Duration::from_secs(30));
        let rest = l.split(&format!("started [{label}] pid ")).nth(1).unwrap();
        rest.split(':').next().unwrap().trim().parse().unwrap()
    }

    /// Waits (bounded) for the launcher to exit; its exit status and every stderr line.
    fn finish(mut self, limit: Duration) -> (std::process::ExitStatus, Vec<String>) {
        let t0 = Instant::now();
        loop {
            while let Ok(l) = self.lines.try_recv() {
                self.seen.push(l);
            }
            if let Some(st) = self.child.try_wait().unwrap() {
                while let Ok(l) = self.lines.recv_timeout(Duration::from_secs(2)) {
                    self.seen.push(l);
                }
                return (st, std::mem::take(&mut self.seen));
            }
            if t0.elapsed() > limit {
                unsafe { libc::kill(-(self.child.id() as i32), libc::SIGKILL) };
                panic!("the launch did not end within {limit:?}:\n{}", self.seen.join("\n"));
            }
            // The launcher's exit is polled: std's Child has no wait with a timeout.
            if let Ok(l) = self.lines.recv_timeout(Duration::from_millis(200)) {
                self.seen.push(l);
            }
        }
    }
}

fn report(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"))
}

fn args(dir: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> =
        if extra.iter().any(|e| e.starts_with("duration:=")) { Vec::new() } else { vec!["duration:=8".to_string()] };
    a.extend([
        "respawn:=false".to_string(),
        format!("record:={}", dir.join("record.jsonl").display()),
        format!("report:={}", dir.join("report.json").display()),
    ]);
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

#[test]
#[ignore = "needs crazyflie_sim (CF_SIM_ENV from scripts/setup-crazyswarm2-sim.sh); scripts/test-all.sh runs it"]
fn a_mission_takes_off_covers_like_swarm_sim_and_lands() {
    let (dir, domain) = (out_dir("mission"), 81);
    let _sim = start_sim(&dir, domain);
    let t0 = Instant::now();
    let l = Launch::start(&args(&dir, &[]), domain);
    let (st, lines) = l.finish(FLIGHT_LIMIT);
    let wall = t0.elapsed();
    assert!(st.success(), "launch failed:\n{}", lines.join("\n"));
    let r = report(&dir.join("report.json"));
    assert_eq!(r["completed"], true, "{r}");
    assert_eq!(r["covered_full_duration"], true, "{r}");
    let cfg = Config::load(&root().join("config/arena.yaml")).unwrap();
    let fl = cfg.flight.clone().unwrap();
    let d = cfg.control.cbf.collision_distance_m;
    // Safety: never closer than D in 3-D (robots on different layers) nor in the plane.
    assert!(f(&r, "min_distance_3d_m") >= d, "{r}");
    assert!(f(&r, "min_distance_2d_m") >= d, "{r}");
    assert_eq!(r["too_close_ticks"], 0, "{r}");
    let robots = r["robots"].as_array().unwrap();
    assert_eq!(robots.len(), 3);
    for (i, rb) in robots.iter().enumerate() {
        assert_eq!(rb["took_off"], true, "{rb}");
        assert_eq!(rb["hovers"].as_array().unwrap().len(), 0, "no safety hover in a clean flight: {rb}");
        // At its layer's altitude while covering (Mellinger holds about 5 cm low in crazyflie_sim).
        let alt = fl.altitude_of(i);
        for k in ["cover_z_min_m", "cover_z_max_m"] {
            assert!((f(rb, k) - alt).abs() <= fl.altitude_tolerance_m, "robot {}: {k} {rb}", i + 1);
        }
        // Tracking: the reference never runs more than leash_m ahead; flown within 0.12 m of it.
        assert!(f(rb, "tracking_max_m") <= 0.12, "robot {}: {rb}", i + 1);
        // The firmware's watchdog (500 ms) never comes near: setpoints at 50 Hz of sim time.
        assert!(f(rb, "max_setpoint_gap_s") <= 0.1, "robot {}: {rb}", i + 1);
        // Landed.
        assert!(f(rb, "final_z_m") < 0.05, "robot {}: {rb}", i + 1);
    }
    // ζ(t) as a swarm_sim (headless) run of the same plan: within 0.05 at every record step. The
    // flight differs by its real-time step protocol (the controllers answer each pose with the
    // newest patch, one step old), by robots that lag their references (≤ the tracking bound
    // above) and by the start where the take-off left them (within a few cm of the bases).
    let rec: RunRecord =
        serde_json::from_str(std::fs::read_to_string(dir.join("record.jsonl")).unwrap().trim()).unwrap();
    assert_eq!(rec.engine, "crazyswarm2");
    let sc = prepare(&cfg, "arena", &[cfg.allocation.regions]).unwrap();
    let h = run_one(&cfg, &sc, cfg.allocation.regions, 0, 8.0);
    assert_eq!(rec.samples.t_s.len(), h.samples.t_s.len());
    let mut worst = 0.0f64;
    for (k, (&a, &b)) in rec.samples.zeta.iter().zip(&h.samples.zeta).enumerate() {
        worst = worst.max((a - b).abs());
        assert!((a - b).abs() <= 0.05, "t = {}: ζ flown {a}, swarm_sim {b}", rec.samples.t_s[k]);
    }
    let (z0, z1) = (rec.samples.zeta[0], *rec.samples.zeta.last().unwrap());
    assert!(z1 < z0 - 0.2, "ζ falls: {z0} → {z1}");
    eprintln!("flight: {:.0} s wall, ζ {z0:.3} → {z1:.3}, largest |Δζ| vs swarm_sim {worst:.4}", wall.as_secs_f64());
}

#[test]
#[ignore = "needs crazyflie_sim (CF_SIM_ENV from scripts/setup-crazyswarm2-sim.sh); scripts/test-all.sh runs it"]
fn a_killed_controller_a_pose_dropout_and_a_geofence_breach_each_hover_then_land_and_leave_the_plan() {
    let (dir, domain) = (out_dir("faults"), 82);
    let _sim = start_sim(&dir, domain);
    // Poses from a relay of /tf to /cfK/pose (the hardware server's topics), with two faults:
    // robot 2's poses stop at sim time 7 s, robot 3's drift out of the arena from 6 s on.
    let relay = spawn_group(
        in_sim_env(
            "exec python -u tests/crazyswarm2/pose_relay.py cf1 cf2 cf3 --drop cf2@7.0 --drift cf3@6.0:1.0",
            domain,
        ),
        &dir.join("relay.log"),
    );
    // With online re-allocation: each robot the bridge lands leaves the plan.
    let mut l =
        Launch::start(&args(&dir, &["pose_source:=pose", "config:=tests/fixtures/valid/arena-adaptive.yaml"]), domain);
    let controller_1 = l.pid_of("coverage_controller");
    l.wait_for("every robot answered step 0: covering", Duration::from_secs(300));
    // Robot 1's controller dies mid-flight (not respawned): its robot hovers, then lands.
    // SAFETY: kill(2) on a child of the launcher.
    assert_eq!(unsafe { libc::kill(controller_1, libc::SIGKILL) }, 0);
    let (st, lines) = l.finish(FLIGHT_LIMIT);
    drop(relay);
    let all = lines.join("\n");
    // Every robot left the mission for its fault: the bridge lands them all and fails the mission.
    assert!(!st.success(), "{all}");
    assert!(all.contains("every robot left the mission"), "{all}");
    // Robot 1 landed first: the allocator re-planned for robots 2 and 3 (the operator state).
    assert!(all.contains("robot 1: leaves the mission (operator state)"), "{all}");
    assert!(all.contains("re-allocation: plan version 2 with") && all.contains("for robots [2, 3]"), "{all}");
    let r = report(&dir.join("report.json"));
    let robots = r["robots"].as_array().unwrap();
    let hovers = |i: usize| {
        robots[i]["hovers"].as_array().unwrap().iter().map(|h| h.as_str().unwrap().to_owned()).collect::<Vec<_>>()
    };
    assert_eq!(hovers(0).first().map(String::as_str), Some("no fresh cmd_vel"), "{r}");
    assert_eq!(hovers(1).first().map(String::as_str), Some("pose stale"), "{r}");
    assert_eq!(hovers(2).first().map(String::as_str), Some("outside the geofence"), "{r}");
    // Robot 1 lands hover_before_land_s after its hover; the other two land when the last robot
    // has left the mission (their hover reasons cannot clear), which ends it.
    for who in ["robot 1 (cf1): landing: no fresh cmd_vel", "robot 2 (cf2): landing:", "robot 3 (cf3): landing:"] {
        assert!(all.contains(who), "{who}: {all}");
    }
    for (i, rb) in robots.iter().enumerate() {
        assert_eq!(rb["took_off"], true, "{rb}");
        // Robot 2's last pose is from before the dropout: its height is what the bridge saw.
        if i != 1 {
            assert!(f(rb, "final_z_m") < 0.05, "robot {}: {rb}", i + 1);
        }
    }
    assert!(r["completed"] == true, "every robot landed: {r}");
}

#[test]
#[ignore = "needs crazyflie_sim (CF_SIM_ENV from scripts/setup-crazyswarm2-sim.sh); scripts/test-all.sh runs it"]
fn an_emergency_stop_mid_flight_calls_crazyswarm2s_emergency_and_stops_every_stream() {
    let (dir, domain) = (out_dir("estop"), 83);
    let _sim = start_sim(&dir, domain);
    let mut l = Launch::start(&args(&dir, &["duration:=30"]), domain);
    l.wait_for("every robot answered step 0: covering", Duration::from_secs(300));
    // An operator's `ros2 service call /swarm/emergency_stop std_srvs/srv/Trigger`, from rclpy.
    let out =
        in_sim_env("exec python -u tests/crazyswarm2/call_trigger.py /swarm/emergency_stop", domain).output().unwrap();
    let reply = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success() && reply.contains("reply: success=True"), "{reply}");
    let (st, lines) = l.finish(FLIGHT_LIMIT);
    let all = lines.join("\n");
    assert!(!st.success(), "an emergency stop fails the mission: {all}");
    assert!(all.contains("emergency stop: /all/emergency called, no more setpoints"), "{all}");
    // Crazyswarm2 got the emergency (crazyflie_sim logs it; it stops nothing in simulation).
    let sim_log = std::fs::read_to_string(dir.join("sim.log")).unwrap();
    assert!(sim_log.contains("[all] emergency"), "{sim_log}");
    let r = report(&dir.join("report.json"));
    assert_eq!(r["failure"], "emergency stop", "{r}");
    assert_eq!(r["covered_full_duration"], false, "{r}");
}
