//! rosbag2 recordings (`swarm_sim --bag DIR`): a lockstep run's bag is a rosbag2 MCAP bag (profile
//! `ros2`, `ros2msg` schemas, `cdr` channels, `metadata.yaml`), every message of every channel
//! decodes as its type and re-encodes to the same bytes, the run read back from the bag is the
//! run's record, two runs give byte-identical bags, and a swarm_sim killed mid-run leaves a bag
//! readable up to its last chunk.
//!
//! Domains 120–122 (one per run).

mod common;

use common::*;
use coverage_msgs::coverage_swarm_msgs::{RegionAssignment, RegionStatus};
use coverage_msgs::diagnostic_msgs::DiagnosticArray;
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
use coverage_msgs::nav_msgs::OccupancyGrid;
use coverage_msgs::rosgraph_msgs::Clock;
use coverage_nodes::allocator::{run_task_allocator, AllocatorOptions};
use coverage_nodes::bag::headless::cdr;
use coverage_nodes::bag::read::{decode, read_run, rec_of};
use coverage_nodes::bag::writer::CDR_LE_HEADER;
use coverage_nodes::bag::Rec;
use coverage_nodes::cli::RosArgs;
use coverage_nodes::density_server::{run_density_server, DensityOptions};
use coverage_nodes::ros::context;
use coverage_nodes::sim::{SimOptions, SimOutcome};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarm-bag-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The whole graph in this process, the allocator and the density servers on sim time (as
/// `launch_specs/paper.yaml` with `bag:=`), swarm_sim recording into `bag`.
async fn run_recorded(domain: u16, plan: Arc<coverage_nodes::plan::Plan>, bag: PathBuf) -> SimOutcome {
    let ctx = context(domain).unwrap();
    let stop = Stop::new();
    let sim_time = RosArgs { use_sim_time: true, ..RosArgs::default() };
    let alloc = {
        let (ctx, plan, sig, ros) = (ctx.clone(), plan.clone(), stop.signal(), sim_time.clone());
        tokio::spawn(async move { run_task_allocator(&ctx, &plan, AllocatorOptions { ros }, sig).await.unwrap() })
    };
    let dens: Vec<_> = (1..=plan.l())
        .map(|region| {
            let (ctx, sig, ros) = (ctx.clone(), stop.signal(), sim_time.clone());
            let o = DensityOptions { region, ros, ..DensityOptions::default() };
            tokio::spawn(async move { run_density_server(&ctx, o, sig).await.unwrap() })
        })
        .collect();
    let ctls: Vec<_> =
        (1..=plan.selection.robots).map(|i| spawn_controller(&ctx, i, Duration::from_secs(60), &stop)).collect();
    let opts = SimOptions { bag: Some(bag), ..SimOptions::default() };
    let out = run_sim(&ctx, &plan, opts, std::future::pending()).await.expect("sim");
    stop.fire();
    alloc.await.unwrap();
    futures::future::join_all(dens).await.into_iter().for_each(|r| {
        r.unwrap();
    });
    futures::future::join_all(ctls).await.into_iter().for_each(|r| {
        r.unwrap();
    });
    drop(ctx);
    out
}

fn mcap_of(dir: &Path) -> PathBuf {
    let name = dir.file_name().unwrap().to_str().unwrap();
    dir.join(format!("{name}_0.mcap"))
}

/// `data` (plain little-endian CDR) decodes as `M` and encodes back to exactly `data`.
fn round_trips<M: DeserializeOwned + Serialize>(data: &[u8]) -> Result<(), String> {
    if data.get(..4) != Some(&CDR_LE_HEADER[..]) {
        return Err(format!("encapsulation header {:?}", data.get(..4)));
    }
    let m: M = decode(data).map_err(|e| e.to_string())?;
    let again = cdr(&m).map_err(|e| e.to_string())?;
    if again != data[4..] {
        return Err(format!("re-encoded to {} bytes, recorded {} after the header", again.len(), data.len() - 4));
    }
    Ok(())
}

fn check_message(type_name: &str, data: &[u8]) -> Result<(), String> {
    match type_name {
        "coverage_swarm_msgs/msg/RegionAssignment" => round_trips::<RegionAssignment>(data),
        "coverage_swarm_msgs/msg/RegionStatus" => round_trips::<RegionStatus>(data),
        "geometry_msgs/msg/PoseArray" => round_trips::<PoseArray>(data),
        "geometry_msgs/msg/PoseStamped" => round_trips::<PoseStamped>(data),
        "geometry_msgs/msg/TwistStamped" => round_trips::<TwistStamped>(data),
        "rosgraph_msgs/msg/Clock" => round_trips::<Clock>(data),
        "diagnostic_msgs/msg/DiagnosticArray" => round_trips::<DiagnosticArray>(data),
        "nav_msgs/msg/OccupancyGrid" => round_trips::<OccupancyGrid>(data),
        other => Err(format!("unexpected type {other}")),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lockstep_bag_is_rosbag2_mcap_holds_the_run_and_is_reproducible() {
    let (l, start, duration) = (3, 0, 2.0);
    let cfg = config(duration);
    let plan = plan(cfg.clone(), l, start);
    let n = plan.selection.robots;
    let steps = (duration / cfg.simulation.dt_s).round() as u64;
    let root = tmp("lockstep");
    // The same bag name in two places (the name is in the file's metadata).
    let (a, b) = (root.join("a/run"), root.join("b/run"));
    let out = run_recorded(120, plan.clone(), a.clone()).await;
    assert!(out.completed);
    assert_eq!(out.steps, steps);

    // metadata.yaml as `ros2 bag record` writes it.
    let yaml: serde_norway::Value =
        serde_norway::from_str(&std::fs::read_to_string(a.join("metadata.yaml")).unwrap()).unwrap();
    let info = &yaml["rosbag2_bagfile_information"];
    assert_eq!(info["version"].as_u64(), Some(9));
    assert_eq!(info["storage_identifier"].as_str(), Some("mcap"));
    assert_eq!(info["ros_distro"].as_str(), Some("jazzy"));
    assert_eq!(info["relative_file_paths"][0].as_str(), Some("run_0.mcap"));
    let yaml_topics: BTreeMap<String, u64> = info["topics_with_message_count"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|t| {
            let m = &t["topic_metadata"];
            assert_eq!(m["serialization_format"].as_str(), Some("cdr"));
            assert!(m["type_description_hash"].as_str().unwrap().starts_with("RIHS01_"));
            (m["name"].as_str().unwrap().to_owned(), t["message_count"].as_u64().unwrap())
        })
        .collect();
    // Every recorded topic: assignments, poses, clock, n robot poses, l statuses, n commands,
    // diagnostics, l grids.
    assert_eq!(yaml_topics.len(), 3 + n + l + n + 1 + l);

    // The MCAP file, read with the mcap crate.
    let bytes = std::fs::read(mcap_of(&a)).unwrap();
    let header = mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .find_map(|r| match r.unwrap() {
            mcap::records::Record::Header(h) => Some(h),
            _ => None,
        })
        .expect("a header record");
    assert_eq!(header.profile, "ros2");
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(stats.channel_count as usize, yaml_topics.len());
    assert_eq!(Some(stats.message_count), info["message_count"].as_u64());
    let mut per_topic: BTreeMap<String, u64> = BTreeMap::new();
    let mut per_step: BTreeMap<(Rec, u64), u64> = BTreeMap::new();
    let mut last_log = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let ch = &m.channel;
        assert_eq!(ch.message_encoding, "cdr", "{}", ch.topic);
        let schema = ch.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "ros2msg", "{}", ch.topic);
        assert!(ch.metadata["offered_qos_profiles"].contains("reliability"), "{}", ch.topic);
        assert!(ch.metadata["topic_type_hash"].starts_with("RIHS01_"), "{}", ch.topic);
        check_message(&schema.name, &m.data).unwrap_or_else(|e| panic!("{} at {} ns: {e}", ch.topic, m.log_time));
        assert!(m.log_time >= last_log, "log times in order");
        last_log = m.log_time;
        *per_topic.entry(ch.topic.clone()).or_default() += 1;
        *per_step.entry((rec_of(&ch.topic).unwrap(), m.log_time)).or_default() += 1;
    }
    assert_eq!(per_topic, yaml_topics);
    // Nothing re-sent twice, nothing missing: one sample a step of the per-step topics.
    let dt_ns = (cfg.simulation.dt_s * 1e9).round() as u64;
    // (The controllers answer the final step's poses too: a command that is never applied.)
    for rec in [Rec::Poses, Rec::Clock, Rec::Pose(0), Rec::Pose(n - 1), Rec::Cmd(0), Rec::Cmd(n - 1)] {
        assert_eq!(per_topic[&rec.topic()], steps + 1, "{}", rec.topic());
    }
    // One message per topic and step (the ℓ assignments share one topic).
    let twice: Vec<_> = per_step.iter().filter(|((r, _), c)| **c > 1 && *r != Rec::Assignments).collect();
    assert!(twice.is_empty(), "more than one message of a topic at a step: {twice:?}");
    assert_eq!(per_step.get(&(Rec::Poses, steps * dt_ns)), Some(&1));
    assert_eq!(per_topic[&Rec::Assignments.topic()], l as u64);
    assert!(per_topic[&Rec::Grid(0).topic()] >= 1);
    assert!(per_topic[&Rec::Diagnostics.topic()] >= 2);

    // The run read back from the bag is the run's record.
    let back = read_run(&a).unwrap();
    assert_eq!(back.truncated, None);
    let mut same = back.record.clone();
    same.engine = out.record.engine.clone();
    same.wall_time_s = out.record.wall_time_s;
    assert_eq!(same.samples, out.record.samples);
    assert_eq!(same.qp, out.record.qp);
    for (x, y) in same.travel_m.iter().zip(&out.record.travel_m) {
        assert!((x - y).abs() <= 1e-9, "travel {x} vs {y}");
    }
    assert!((same.min_distance_m - out.record.min_distance_m).abs() <= 1e-12);
    same.travel_m = out.record.travel_m.clone();
    same.min_distance_m = out.record.min_distance_m;
    assert_eq!(same, out.record);

    // A second run on another domain: the same bytes.
    let out_b = run_recorded(121, plan.clone(), b.clone()).await;
    assert!(out_b.completed);
    let bytes_b = std::fs::read(mcap_of(&b)).unwrap();
    assert!(bytes == bytes_b, "two runs' MCAP files differ ({} vs {} bytes)", bytes.len(), bytes_b.len());
    let meta = |d: &Path| std::fs::read_to_string(d.join("metadata.yaml")).unwrap();
    assert_eq!(meta(&a), meta(&b));
    // An existing bag directory is never overwritten.
    let ctx = context(120).unwrap();
    let err = run_sim(&ctx, &plan, SimOptions { bag: Some(a.clone()), ..SimOptions::default() }, async {})
        .await
        .expect_err("an existing bag directory");
    assert!(err.to_string().contains("exists"), "{err}");
    let _ = std::fs::remove_dir_all(&root);
}

fn spawn(exe: &str, args: &[String], log: &Path, domain: u16) -> std::process::Child {
    Command::new(exe)
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .expect("spawn node")
}

/// swarm_sim killed (SIGKILL) mid-run: the bag has no summary and no `metadata.yaml`, and reads
/// up to its last complete chunk (every message before it decodes).
#[test]
fn a_killed_run_leaves_a_bag_readable_up_to_its_last_chunk() {
    const DOMAIN: u16 = 122;
    let dir = tmp("killed");
    let bag = dir.join("bag");
    let cfgp = format!("{}/../config/paper.yaml", env!("CARGO_MANIFEST_DIR"));
    let sel = ["--config", &cfgp, "--scenario", SCENARIO, "--regions", "1"].map(String::from).to_vec();
    let log = |n: &str| dir.join(format!("{n}.log"));
    let mut children = vec![spawn(env!("CARGO_BIN_EXE_task_allocator"), &sel, &log("alloc"), DOMAIN)];
    children.push(spawn(env!("CARGO_BIN_EXE_density_server"), &["--region".into(), "1".into()], &log("dens"), DOMAIN));
    let plan = plan(config(1.0), 1, 0);
    for i in 1..=plan.selection.robots {
        let args = ["--robot".into(), i.to_string(), "--stale-after-ms".into(), "60000".into()];
        children.push(spawn(env!("CARGO_BIN_EXE_coverage_controller"), &args, &log(&format!("ctl{i}")), DOMAIN));
    }
    let mut sim_args = sel.clone();
    sim_args.extend(["--duration-s", "120", "--progress", "false", "--bag"].map(String::from));
    sim_args.push(bag.display().to_string());
    // swarm_sim logs each chunk it flushes (debug): its stderr is read line by line (and kept in
    // its log), and the run is killed once the third chunk is on disk.
    let mut sim = Command::new(env!("CARGO_BIN_EXE_swarm_sim"))
        .args(&sim_args)
        .env("ROS_DOMAIN_ID", DOMAIN.to_string())
        .env("RUST_LOG", "warn,coverage_nodes::bag::writer=debug")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn swarm_sim");
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let stderr = sim.stderr.take().unwrap();
    let mut keep = std::fs::File::create(log("sim")).unwrap();
    let reader = std::thread::spawn(move || {
        use std::io::{BufRead, Write};
        for line in std::io::BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = writeln!(keep, "{line}");
            let _ = tx.send(line);
        }
    });
    let file = mcap_of(&bag);
    let t0 = Instant::now();
    loop {
        let left = Duration::from_secs(120).checked_sub(t0.elapsed()).expect("no 3 chunks within 120 s");
        let line = rx
            .recv_timeout(left)
            .unwrap_or_else(|e| panic!("swarm_sim: no third chunk ({e}): {}", log("sim").display()));
        if line.contains(": chunk 3 written") {
            break;
        }
    }
    let chunk = coverage_nodes::bag::writer::CHUNK_BYTES;
    assert!(std::fs::metadata(&file).unwrap().len() >= 3 * chunk, "three chunks on disk");
    sim.kill().unwrap();
    let status = sim.wait().unwrap();
    reader.join().unwrap();
    for mut c in children {
        let _ = c.kill();
        let _ = c.wait();
    }
    assert!(!status.success());
    assert!(!bag.join("metadata.yaml").exists(), "metadata.yaml only comes with the bag's end");
    let bytes = std::fs::read(&file).unwrap();
    assert!(mcap::Summary::read(&bytes).is_err() || mcap::Summary::read(&bytes).unwrap().is_none());
    // A linear pass reads every message of the complete chunks, then stops at the cut.
    let mut count = 0u64;
    let mut cut = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        match m {
            Ok(m) => {
                let schema = m.channel.schema.as_ref().unwrap();
                check_message(&schema.name, &m.data).unwrap();
                count += 1;
            }
            Err(e) => {
                cut = Some(e.to_string());
                break;
            }
        }
    }
    assert!(cut.is_some(), "a killed bag ends in a cut");
    assert!(count > 1000, "{count} messages before the cut");
    // The run up to the cut, as `swarm figures` reads it.
    let run = read_run(&bag).unwrap();
    assert!(run.truncated.is_some());
    assert_eq!(run.messages, count);
    assert!(run.record.samples.t_s.len() > 10);
    let _ = std::fs::remove_dir_all(&dir);
}
