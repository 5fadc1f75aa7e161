//! What the DDS benches (`dds.rs`, `viz.rs`) share: the paper scene they run, the `--bench` guard,
//! node arguments, process CPU from `/proc`, stopping children, medians.

use std::process::{Child, Command};

/// The paper scenario every bench runs (ℓ = 3 unless a bench says otherwise).
pub const SCENARIO: &str = "clustered-heterogeneous";

pub fn config_path() -> String {
    format!("{}/../config/paper.yaml", env!("CARGO_MANIFEST_DIR"))
}

/// True when `cargo bench` runs this binary (it passes `--bench`); `cargo test --all-targets` runs it
/// without, and cargo's bench discovery with `--list`: then there is nothing to do.
pub fn bench_requested() -> bool {
    let args: Vec<String> = std::env::args().collect();
    if !args.iter().any(|a| a == "--bench") {
        println!("figures are printed by `cargo bench` only (no --bench argument: nothing to do)");
        return false;
    }
    !args.iter().any(|a| a == "--list")
}

/// The common node arguments for the paper scene with ℓ = `l`, then `extra`.
pub fn scenario_args(l: usize, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = ["--config", &config_path(), "--scenario", SCENARIO, "--regions", &l.to_string()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

/// Clock ticks per second of `/proc/PID/stat` (`getconf CLK_TCK`; 100 if that fails).
pub fn clock_ticks() -> f64 {
    Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .ok()
        .and_then(|o| String::from_utf8_lossy(&o.stdout).trim().parse().ok())
        .unwrap_or(100.0)
}

/// CPU seconds (user + system) process `pid` has used so far, from `/proc` (None elsewhere or once
/// it has gone).
pub fn cpu_s(pid: u32, tick_hz: f64) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the ")" that ends the command name: state is field 3, utime 14, stime 15.
    let rest: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let t = |k: usize| rest.get(k - 3).and_then(|v| v.parse::<f64>().ok());
    Some((t(14)? + t(15)?) / tick_hz)
}

/// SIGTERM (the nodes' clean shutdown), then wait.
pub fn terminate(c: &mut Child) {
    let _ = Command::new("kill").arg("-TERM").arg(c.id().to_string()).status();
    let _ = c.wait();
}

/// The median (upper middle for an even count); NaN for none.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}
