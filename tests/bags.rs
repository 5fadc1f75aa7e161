//! `swarm experiment --bags` (a rosbag2 bag of every headless run) and `swarm figures --bag` (the
//! summary and figures from bags), end to end through the binary.

mod common;

use common::swarm;
use std::path::{Path, PathBuf};
use std::process::Output;

const SMALL: &str = "tests/fixtures/valid/small.yaml";

fn text(o: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn ok(o: &Output) {
    assert!(o.status.success(), "{}", text(o));
}

fn fails_naming(o: &Output, want: &str) {
    assert_eq!(o.status.code(), Some(2), "{}", text(o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(want), "stderr does not name '{want}':\n{err}");
}

fn experiment(out: &Path, regions: &str, starts: &str, duration_s: &str, extra: &[&str]) -> Output {
    let mut args = vec![
        "experiment",
        "--config",
        SMALL,
        "--regions",
        regions,
        "--starts",
        starts,
        "--duration-s",
        duration_s,
        "--no-figures",
        "--threads",
        "2",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    swarm(&args)
}

/// The bag directories under `dir/bags`, sorted.
fn bags(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("bags")).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    v
}

/// Every record of `dir/runs`, without the fields that say how it was made (wall time, engine).
fn records(dir: &Path) -> Vec<serde_json::Value> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("runs")).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        for line in std::fs::read_to_string(&f).unwrap().lines() {
            let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
            let o = v.as_object_mut().unwrap();
            assert!(o.remove("wall_time_s").is_some(), "{line:.80}");
            assert!(o.remove("engine").is_some(), "{line:.80}");
            out.push(v);
        }
    }
    out.sort_by_key(|v| (v["scenario"].to_string(), v["regions"].as_u64(), v["start"].as_u64()));
    out
}

#[test]
fn every_run_gets_a_bag_that_reads_back_to_its_record_and_summary() {
    let d = common::tmp("bags", "experiment");
    let a = d.join("a");
    ok(&experiment(&a, "1..2", "2", "1.0", &["--bags"]));
    let found = bags(&a);
    let names: Vec<String> = found.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
    let mut want = Vec::new();
    for s in ["centre-trio", "corners-trio"] {
        for l in 1..=2 {
            for start in 0..2 {
                want.push(format!("{s}_l{l}_s{start}"));
            }
        }
    }
    assert_eq!(names, want, "one bag per run (scenario, ℓ, start)");
    for b in &found {
        let name = b.file_name().unwrap().to_string_lossy().into_owned();
        assert!(b.join("metadata.yaml").is_file(), "{}", b.display());
        assert!(b.join(format!("{name}_0.mcap")).is_file(), "{}", b.display());
    }

    // The same experiment again: byte-identical bags (headless bags are deterministic).
    let b = d.join("b");
    ok(&experiment(&b, "1..2", "2", "1.0", &["--bags"]));
    for (x, y) in found.iter().zip(bags(&b)) {
        for f in ["metadata.yaml".to_string(), format!("{}_0.mcap", x.file_name().unwrap().to_string_lossy())] {
            assert!(std::fs::read(x.join(&f)).unwrap() == std::fs::read(y.join(&f)).unwrap(), "{} differs", f);
        }
    }

    // Bags only: the records read back from them equal the experiment's, and so does the summary.
    let f = d.join("from-bags");
    let mut args = vec!["figures".to_string(), "--config".into(), SMALL.into()];
    for b in &found {
        args.extend(["--bag".to_string(), b.to_str().unwrap().to_string()]);
    }
    args.extend(["--out".to_string(), f.to_str().unwrap().to_string()]);
    let o = swarm(&args.iter().map(String::as_str).collect::<Vec<_>>());
    ok(&o);
    assert_eq!(records(&f), records(&a), "records read from the bags");
    let summary = |d: &Path| std::fs::read_to_string(d.join("summary.json")).unwrap();
    assert_eq!(summary(&f), summary(&a), "summary from the bags");
    assert!(f.join("figures").read_dir().unwrap().count() >= 6, "figures drawn");

    // Without --bags nothing is recorded.
    let c = d.join("c");
    ok(&experiment(&c, "1..2", "2", "1.0", &[]));
    assert!(!c.join("bags").exists());
}

#[test]
fn figures_from_bags_refuses_what_it_cannot_use() {
    let d = common::tmp("bags", "errors");
    let a = d.join("a");
    // 20 s: a bag of several chunks, so that one cut short still has complete ones.
    ok(&experiment(&a, "1", "1", "20", &["--bags", "--scenarios", "corners-trio"]));
    let bag = bags(&a).remove(0);
    let bag = bag.to_str().unwrap();
    fails_naming(&swarm(&["figures", "--config", SMALL, "--bag", bag]), "--out");
    let missing = d.join("no-such-bag");
    let o = swarm(&[
        "figures",
        "--config",
        SMALL,
        "--bag",
        missing.to_str().unwrap(),
        "--out",
        d.join("x").to_str().unwrap(),
    ]);
    fails_naming(&o, "no-such-bag");
    // An experiment directory is not overwritten with the bags' records.
    let o = swarm(&["figures", "--config", SMALL, "--bag", bag, "--out", a.to_str().unwrap()]);
    fails_naming(&o, "holds an experiment's records");
    assert!(a.join("runs").read_dir().unwrap().count() > 0, "the experiment's records are left alone");

    // A bag cut short (its last chunk gone, as after a killed recorder) is refused.
    let cut = d.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    let name = Path::new(bag).file_name().unwrap().to_string_lossy().into_owned();
    let bytes = std::fs::read(Path::new(bag).join(format!("{name}_0.mcap"))).unwrap();
    std::fs::write(cut.join("cut.mcap"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    let o = swarm(&[
        "figures",
        "--config",
        SMALL,
        "--bag",
        cut.join("cut.mcap").to_str().unwrap(),
        "--out",
        d.join("y").to_str().unwrap(),
    ]);
    fails_naming(&o, "cut short");

    // Wherever a killed recorder cuts the file (past its first chunks), the run reads back up to
    // its last complete step, never failing on a step whose statuses fell beyond the cut.
    let chunk = coverage_nodes::bag::writer::CHUNK_BYTES as usize;
    assert!(bytes.len() > 4 * chunk, "a bag of several chunks: {} B", bytes.len());
    let mut read = 0;
    for at in (2 * chunk..bytes.len()).step_by(chunk / 7) {
        let f = cut.join(format!("at-{at}.mcap"));
        std::fs::write(&f, &bytes[..at]).unwrap();
        let run = coverage_nodes::bag::read::read_run(&f).unwrap_or_else(|e| panic!("cut at byte {at}: {e}"));
        assert!(run.truncated.is_some(), "cut at byte {at}");
        assert!(!run.record.samples.t_s.is_empty(), "cut at byte {at}");
        read += 1;
    }
    assert!(read >= 10, "{read} cuts");
}
