//! `swarm launch launch_specs/paper.yaml` with the real node binaries as separate processes: a short
//! lockstep run over DDS with a non-default ℓ (4 regions: 4 density servers from the spec's
//! `for_each`) ends by itself (exit_on_done on swarm_sim) and its record equals the headless run.
//! The node binaries must sit beside `swarm` (`cargo test --workspace` builds them all).

use coverage_core::config::Config;
use coverage_core::experiment::{prepare, run_one};
use coverage_core::record::RunRecord;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn paper_spec_with_four_regions_runs_the_nodes_in_lockstep_and_the_record_equals_the_headless_run() {
    let swarm = PathBuf::from(env!("CARGO_BIN_EXE_swarm"));
    let dir = swarm.parent().unwrap();
    for exe in ["swarm_sim", "task_allocator", "density_server", "coverage_controller"] {
        assert!(dir.join(exe).exists(), "{exe} is not built beside swarm: run `cargo test --workspace`");
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let cfg = Config::load(&root.join("config/paper.yaml")).unwrap();
    let (scenario, l, duration_s) = ("clustered-heterogeneous", 4, 1.0);
    assert_ne!(cfg.allocation.regions, l, "ℓ must differ from the config's default");
    let out = std::env::temp_dir().join(format!("swarm-launch-nodes-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    let record = out.join("run.jsonl");
    let t0 = Instant::now();
    let o = Command::new(&swarm)
        .args(["launch", root.join("launch_specs/paper.yaml").to_str().unwrap()])
        .arg(format!("scenario:={scenario}"))
        .arg(format!("regions:={l}"))
        .arg(format!("duration:={duration_s}"))
        .arg(format!("record:={}", record.display()))
        .arg("stale_after_ms:=5000")
        .env("ROS_DOMAIN_ID", "71")
        .env("RUST_LOG", "warn")
        .current_dir(&root)
        .output()
        .unwrap();
    let (so, se) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "launch failed:\n{so}\n{se}");
    assert!(t0.elapsed() < Duration::from_secs(300));
    // A clean run ends in a clean shutdown (the launcher SIGINTs the nodes once swarm_sim is done).
    let errors: Vec<&str> = se.lines().filter(|l| l.contains("ERROR")).collect();
    assert!(errors.is_empty(), "a clean run and shutdown print no ERROR line: {errors:#?}");
    // Every node was started as its own process: ℓ density servers, n controllers (labels made
    // unique in spec order).
    let n = cfg.robot_sets[&cfg.scenario(scenario).unwrap().robots].radii_m.len();
    let started = |label: &str| se.contains(&format!("started [{label}] "));
    let nth = |base: &str, k: usize| if k == 1 { base.to_string() } else { format!("{base}-{k}") };
    assert!(started("task_allocator") && started("swarm_sim"), "{se}");
    assert!((1..=l).all(|j| started(&nth("density_server", j))) && !started(&nth("density_server", l + 1)), "{se}");
    assert!((1..=n).all(|i| started(&nth("coverage_controller", i))) && !started(&nth("coverage_controller", n + 1)));
    assert!(se.contains("__ns:=/region_4"), "{se}");
    let r: RunRecord = serde_json::from_str(std::fs::read_to_string(&record).unwrap().trim()).unwrap();
    assert_eq!(r.engine, "dds-lockstep");
    assert_eq!(r.samples.t_s.len(), 11, "1 s sampled every 0.1 s");
    let sc = prepare(&cfg, scenario, &[l]).unwrap();
    let h = run_one(&cfg, &sc, l, 0, duration_s);
    for i in 0..n {
        for k in 0..r.samples.t_s.len() {
            let d = (r.samples.x[i][k] - h.samples.x[i][k]).hypot(r.samples.y[i][k] - h.samples.y[i][k]);
            assert!(d <= 1e-9, "robot {i} sample {k}: DDS and headless differ by {d} m");
        }
    }
    assert_eq!(r.travel_m, h.travel_m);
    let _ = std::fs::remove_dir_all(&out);
}

/// `bag:=` with `use_sim_time:=true`: the allocator and the density servers follow swarm_sim's
/// `/clock`, so two launches of one plan record byte-identical bags (docs/bags.md).
#[test]
fn paper_spec_bags_on_sim_time_are_byte_identical() {
    let swarm = PathBuf::from(env!("CARGO_BIN_EXE_swarm"));
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let out = std::env::temp_dir().join(format!("swarm-launch-bags-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let launch = |name: &str| {
        // The same bag name (it is written into the bag) in two directories.
        let bag = out.join(name).join("run");
        let o = Command::new(&swarm)
            .args(["launch", root.join("launch_specs/paper.yaml").to_str().unwrap()])
            .args(["regions:=2", "duration:=1.0", "stale_after_ms:=5000", "use_sim_time:=true"])
            .arg(format!("record:={}", out.join(format!("{name}.jsonl")).display()))
            .arg(format!("bag:={}", bag.display()))
            .env("ROS_DOMAIN_ID", "72")
            .env("RUST_LOG", "warn")
            .current_dir(&root)
            .output()
            .unwrap();
        let se = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "launch failed:\n{se}");
        let file = |f: &str| std::fs::read(bag.join(f)).unwrap_or_else(|e| panic!("{}/{f}: {e}", bag.display()));
        (file("run_0.mcap"), file("metadata.yaml"))
    };
    let (a, b) = (launch("a"), launch("b"));
    assert!(a.0.len() > 10_000, "a bag with the run in it: {} B", a.0.len());
    assert!(a.0 == b.0, "the MCAP files differ ({} B and {} B)", a.0.len(), b.0.len());
    assert!(a.1 == b.1, "metadata.yaml differs:\n{}\n{}", String::from_utf8_lossy(&a.1), String::from_utf8_lossy(&b.1));
    let _ = std::fs::remove_dir_all(&out);
}
