//! `swarm launch` with the real node binaries as separate processes: a small lockstep run over
//! DDS ends by itself (exit_on_done on swarm_sim) and its record equals the headless run.
//! The node binaries must sit beside `swarm` (`cargo test --workspace` builds them all).

use coverage_core::config::Config;
use coverage_core::experiment::{prepare, run_one};
use coverage_core::record::RunRecord;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn launcher_runs_the_nodes_in_lockstep_and_the_record_equals_the_headless_run() {
    let swarm = PathBuf::from(env!("CARGO_BIN_EXE_swarm"));
    let dir = swarm.parent().unwrap();
    for exe in ["swarm_sim", "task_allocator", "density_server", "coverage_controller"] {
        assert!(dir.join(exe).exists(), "{exe} is not built beside swarm: run `cargo test --workspace`");
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("swarm-launch-nodes-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let record = out.join("run.jsonl");
    let t0 = Instant::now();
    let o = Command::new(&swarm)
        .args(["launch", root.join("tests/fixtures/launch/nodes_small.yaml").to_str().unwrap()])
        .arg(format!("record:={}", record.display()))
        .env("ROS_DOMAIN_ID", "71")
        .env("RUST_LOG", "warn")
        .current_dir(root)
        .output()
        .unwrap();
    let (so, se) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "launch failed:\n{so}\n{se}");
    assert!(t0.elapsed() < Duration::from_secs(120));
    // Every node was started as its own process and stopped cleanly.
    for name in ["task_allocator", "density_server_1", "density_server_2", "controller_1", "controller_3", "swarm_sim"]
    {
        assert!(se.contains(&format!("started [{name}]")), "{name} not started:\n{se}");
    }
    let r: RunRecord = serde_json::from_str(std::fs::read_to_string(&record).unwrap().trim()).unwrap();
    assert_eq!(r.engine, "dds-lockstep");
    assert_eq!(r.samples.t_s.len(), 21, "2 s sampled every 0.1 s");
    let cfg = Config::load(&root.join("tests/fixtures/valid/small.yaml")).unwrap();
    let sc = prepare(&cfg, "corners-trio", &[2]).unwrap();
    let h = run_one(&cfg, &sc, 2, 0, 2.0);
    for i in 0..3 {
        for k in 0..r.samples.t_s.len() {
            let d = (r.samples.x[i][k] - h.samples.x[i][k]).hypot(r.samples.y[i][k] - h.samples.y[i][k]);
            assert!(d <= 1e-9, "robot {i} sample {k}: DDS and headless differ by {d} m");
        }
    }
    assert_eq!(r.travel_m, h.travel_m);
    let _ = std::fs::remove_dir_all(&out);
}
