//! The `swarm` binary end to end: allocate, a small experiment, and bad arguments.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;

use common::swarm;

fn tmp(name: &str) -> PathBuf {
    common::tmp("cli", name)
}

fn text(o: &Output) -> (String, String) {
    (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// `swarm allocate | head -1`: a reader that closes the pipe early ends the output, not the
/// program with a panic.
#[test]
fn a_closed_stdout_pipe_ends_the_output_quietly() {
    for args in [&["allocate", "--regions", "3"][..], &["allocate"][..]] {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_swarm"))
            .args(args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .env("RUST_LOG", "warn")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("run swarm");
        // Closed before the allocation has printed anything: every write gets EPIPE.
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{args:?}: {:?}\n{err}", o.status);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn allocate_prints_and_writes_json() {
    let d = tmp("alloc");
    let json = d.join("a.json");
    let o = swarm(&[
        "allocate",
        "--config",
        "config/paper.yaml",
        "--scenario",
        "clustered-heterogeneous",
        "--regions",
        "3",
        "--json",
        json.to_str().unwrap(),
    ]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.contains("Q1:") && out.contains("Q3:") && !out.contains("Q4:") && !out.contains("Q0:"), "{out}");
    assert!(out.contains("exhaustive optimum"), "{out}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let regions = v["region_list"].as_array().unwrap();
    assert_eq!(regions.len(), 3);
    let mut robots: Vec<u64> =
        regions.iter().flat_map(|r| r["robots"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap())).collect();
    assert!(regions.iter().all(|r| !r["robots"].as_array().unwrap().is_empty()), "every region has a robot");
    robots.sort();
    assert_eq!(robots, vec![0, 1, 2, 3, 4, 5], "every robot allocated exactly once");
    let total: usize = regions.iter().map(|r| r["cells"].as_array().unwrap().len()).sum();
    assert_eq!(total, 80);
    let (m, o) = (v["efficiency_maco"].as_f64().unwrap(), v["efficiency_optimum"].as_f64().unwrap());
    assert!(m > 0.0 && m <= o + 1e-12, "ε M-ACO {m} vs optimum {o}");
}

#[test]
fn bad_arguments_are_named() {
    let cases: &[(&[&str], &str)] = &[
        (&["allocate", "--regions", "7"], "ℓ"),
        (&["allocate", "--config", "nope.yaml"], "nope.yaml"),
        (&["allocate", "--scenario", "moon"], "uniform-homogeneous"),
        (&["allocate", "--start", "50"], "--start 50"),
        (&["experiment", "--regions", "3..1"], "empty"),
        (&["experiment", "--regions", "x"], "--regions 'x'"),
        (&["experiment", "--starts", "0"], "--starts 0"),
        (&["experiment", "--duration=-1"], "--duration"),
        (&["experiment", "--threads", "0"], "--threads 0"),
        (&["allocate", "--config", "tests/fixtures/invalid/zero_radius.yaml"], "robot_sets.trio.radii_m[0]"),
        (&["experiment", "--regions", "1..1000000000000"], "1000000000000 values, above the limit 1000"),
        (&["experiment", "--duration", "1e300"], "--duration-s: the number of steps (duration / dt) is 5.000e301"),
        (&["allocate", "--config", "tests/fixtures/invalid/limit_maco_ants_1e9.yaml"], "allocation.maco.ants"),
        (&["allocate", "--config", "tests/fixtures/invalid/not_utf8.yaml"], "line 2, column"),
        (&["frobnicate"], "frobnicate"),
    ];
    for (args, want) in cases {
        let o = swarm(args);
        let (out, err) = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {out}\n{err}");
        assert!(err.contains(want), "{args:?}: stderr does not name '{want}':\n{err}");
    }
}

#[test]
fn small_experiment_writes_records_summary_and_figures() {
    let d = tmp("exp");
    let o = swarm(&[
        "experiment",
        "--config",
        "tests/fixtures/valid/small.yaml",
        "--regions",
        "1..2",
        "--starts",
        "2",
        "--duration",
        "1",
        "--out",
        d.to_str().unwrap(),
    ]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    for sc in ["corners-trio", "centre-trio"] {
        let p = d.join("runs").join(format!("{sc}.jsonl"));
        let lines: Vec<serde_json::Value> =
            std::fs::read_to_string(&p).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
        assert_eq!(lines.len(), 4, "{sc}: 2 ℓ × 2 starts");
        for r in &lines {
            assert_eq!(r["scenario"], sc);
            assert_eq!(r["samples"]["t_s"].as_array().unwrap().len(), 11, "1 s sampled every 0.1 s");
            assert_eq!(r["samples"]["x"].as_array().unwrap().len(), 3);
            assert_eq!(r["travel_m"].as_array().unwrap().len(), 3);
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["runs"], 8);
    let md = std::fs::read_to_string(d.join("summary.md")).unwrap();
    assert!(md.contains("Table 3") && md.contains("corners-trio"));
    let figs: Vec<_> = std::fs::read_dir(d.join("figures")).unwrap().filter_map(|e| e.ok()).collect();
    assert!(figs.len() >= 6, "figures: {figs:?}");
    // `swarm figures` re-draws them from the records.
    let o = swarm(&["figures", "--config", "tests/fixtures/valid/small.yaml", "--dir", d.to_str().unwrap()]);
    assert!(o.status.success(), "{:?}", text(&o));
    assert!(Path::new(&d.join("summary.md")).exists());
}

#[test]
fn a_config_error_is_printed_once() {
    let o = swarm(&["allocate", "--config", "tests/fixtures/invalid/zero_radius.yaml"]);
    let (_, err) = text(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.matches("must be > 0").count(), 1, "the reason is printed once:\n{err}");
    assert_eq!(err.lines().filter(|l| !l.trim().is_empty()).count(), 1, "one line:\n{err}");
}

#[test]
fn allocate_with_automatic_regions_prints_the_curve_and_uses_the_choice() {
    let d = tmp("auto");
    let cfg = d.join("auto.yaml");
    let text_cfg = std::fs::read_to_string("config/paper.yaml").unwrap().replace("regions: 3 ", "regions: auto ");
    std::fs::write(&cfg, text_cfg).unwrap();
    let o = swarm(&["allocate", "--config", cfg.to_str().unwrap(), "--scenario", "clustered-heterogeneous"]);
    let (out, err) = text(&o);
    assert!(o.status.success(), "{out}\n{err}");
    assert!(out.contains("automatic ℓ: J(ℓ)"), "{out}");
    let chosen_line = out.lines().find(|l| l.starts_with("automatic ℓ = ")).expect("the choice");
    let chosen: usize = chosen_line.trim_start_matches("automatic ℓ = ").trim().parse().unwrap();
    // The curve: ℓ = 1..=6 with J; the chosen one is its minimum and is the one allocated.
    let costs: Vec<(usize, f64)> = out
        .lines()
        .filter_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            (w.len() >= 4).then(|| Some((w[0].parse().ok()?, w[3].parse().ok()?))).flatten()
        })
        .collect();
    assert_eq!(costs.iter().map(|c| c.0).collect::<Vec<_>>(), vec![1, 2, 3, 4, 5, 6], "{out}");
    let best = costs.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    assert_eq!(chosen, best);
    assert!(out.contains(&format!("ℓ = {chosen}")), "the report is for ℓ = {chosen}: {out}");
    assert!(out.contains(&format!("Q{chosen}:")) && !out.contains(&format!("Q{}:", chosen + 1)), "{out}");
}

/// The battery summary's ζ windows (0–300, 300–900, 900 s to the end) are cut at the run's end:
/// a 400 s run has 0–300 s and 300–400 s, no empty window.
#[test]
fn battery_summary_windows_end_with_the_run() {
    let out = std::env::temp_dir().join(format!("swarm-battery-windows-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = common::swarm(&[
        "adaptive",
        "--battery",
        "--starts",
        "1",
        "--duration-s",
        "400",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("battery-summary.md")).unwrap();
    let head = md.lines().find(|l| l.starts_with("| variant |")).expect("the table head");
    assert!(head.starts_with("| variant | mean ζ, 0–300 s | 300–400 s | whole run |"), "{head}");
    let cols = head.matches('|').count();
    for row in md.lines().skip_while(|l| !l.starts_with("| variant |")).take(5) {
        assert_eq!(row.matches('|').count(), cols, "{row}");
    }
    let _ = std::fs::remove_dir_all(&out);
}
