//! What the `swarm` binary's end-to-end tests share.
#![allow(dead_code)]

pub mod launcher;

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs the `swarm` binary from the package root (quiet logs).
pub fn swarm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("RUST_LOG", "warn")
        .output()
        .expect("run swarm")
}

/// A fresh, empty temporary directory `swarm-<suite>-<pid>-<name>`.
pub fn tmp(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarm-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
