//! `swarm launch` supervision, end to end: the built `swarm` binary runs fixture specs whose nodes
//! are `sh` one-liners. Every wait is on an event (a line printed, the launcher exiting) under a
//! bounded timeout; nothing sleeps to synchronise. Nodes that must act later block on a FIFO the
//! test writes into, nodes that must live until stopped `exec cat` on the stdin pipe the launcher
//! never writes.

mod common;

use common::launcher::{gone, Launch};
use std::path::{Path, PathBuf};
use std::time::Duration;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/launch").join(name)
}

/// A FIFO a node blocks on (`read line < FIFO`) until [`release`] writes into it.
struct Fifo(PathBuf);

impl Fifo {
    fn new(tag: &str) -> Fifo {
        let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("launch-{tag}-{}.fifo", std::process::id()));
        let _ = std::fs::remove_file(&p);
        let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0, "mkfifo {}", p.display());
        Fifo(p)
    }

    fn arg(&self) -> String {
        format!("fifo:={}", self.0.display())
    }

    /// Writes a line. Opened read-write (Linux), so this never blocks: the line waits in the FIFO
    /// for the node's reader as long as the returned handle stays open.
    fn release(&self) -> std::fs::File {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new().read(true).write(true).open(&self.0).unwrap();
        writeln!(f, "go").unwrap();
        f
    }
}

impl Drop for Fifo {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

#[tokio::test]
async fn logs_are_prefixed_with_node_names_and_commands_are_printed() {
    let spec = fixture("prefix.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap()]);
    l.out_line("[alpha] hello-alpha").await;
    l.out_line("[beta] hello-beta").await;
    l.expect(true, "alpha's stderr", |s| s == "[alpha] err-alpha").await;
    l.expect(true, "beta's stderr", |s| s == "[beta] err-beta").await;
    l.signal(libc::SIGINT);
    let st = l.finish().await;
    assert_eq!(st.code(), Some(0), "stderr: {:#?}", l.seen_err);
    // The full command lines, as started.
    for who in ["alpha", "beta"] {
        let cmd =
            format!("sh -c 'echo err-$0 >&2; echo pid=$$; echo hello-$0; exec cat' {who} --ros-args -r __node:={who}");
        assert!(
            l.seen_err.iter().any(|s| s.starts_with(&format!("[launch] started [{who}] pid ")) && s.ends_with(&cmd)),
            "no start line for {who}: {:#?}",
            l.seen_err
        );
    }
    // Every line on stdout came from a node, prefixed.
    assert!(l.seen_out.iter().all(|s| s.starts_with("[alpha] ") || s.starts_with("[beta] ")), "{:#?}", l.seen_out);
}

#[tokio::test]
async fn sigint_stops_all_children_and_exits_zero() {
    let spec = fixture("prefix.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap()]);
    let a = l.pid_of("alpha").await;
    let b = l.pid_of("beta").await;
    l.out_line("[alpha] hello-alpha").await;
    l.out_line("[beta] hello-beta").await;
    assert!(!gone(a) && !gone(b));
    l.signal(libc::SIGINT);
    let st = l.finish().await;
    assert_eq!(st.code(), Some(0), "stderr: {:#?}", l.seen_err);
    l.assert_stderr("SIGINT received: stopping alpha, beta");
    l.assert_stderr("node 'alpha' stopped (signal 2 (SIGINT))");
    l.assert_stderr("node 'beta' stopped (signal 2 (SIGINT))");
    assert!(gone(a) && gone(b), "children still exist after the launcher exited");
}

#[tokio::test]
async fn a_failing_on_exit_shutdown_node_stops_the_others_and_fails_the_launch_naming_it() {
    let fifo = Fifo::new("fail");
    let spec = fixture("fail.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap(), &fifo.arg()]);
    let steady = l.pid_of("steady").await;
    l.out_line("[steady] ready").await;
    l.out_line("[bad] waiting").await;
    let _w = fifo.release();
    let st = l.finish().await;
    assert!(!st.success(), "the launcher exited 0; stderr: {:#?}", l.seen_err);
    l.assert_stderr("[bad] failing");
    l.assert_stderr("[launch] node 'bad' exited with exit code 3; it is on_exit: shutdown, so the launch ends");
    l.assert_stderr("'bad' exited (on_exit: shutdown): stopping steady");
    l.assert_stderr("error: launch failed: node 'bad' exited with exit code 3");
    l.assert_stderr("node 'steady' stopped");
    assert!(gone(steady), "steady still runs");
}

/// Respawn as ROS 2 launch does it: a killed `respawn` node is started again after its delay, up to
/// `respawn_max_retries` times; a plain node's failure is logged and the launch goes on (failing
/// when it ends); every exit and restart is logged.
#[tokio::test]
async fn a_killed_respawn_node_is_started_again_after_its_delay_until_its_limit() {
    let fifo = Fifo::new("respawn");
    let spec = fixture("respawn.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap(), &fifo.arg()]);
    let steady = l.pid_of("steady").await;
    let mut pids = vec![l.pid_of("victim").await];
    for k in 1..=3 {
        let old = *pids.last().unwrap();
        let t_kill = std::time::Instant::now();
        // SAFETY: kill(2) on a child of the launcher that printed its pid and runs `cat`.
        assert_eq!(unsafe { libc::kill(old, libc::SIGKILL) }, 0);
        let exited = "[launch] node 'victim' exited with signal 9 (SIGKILL)";
        if k <= 2 {
            let want = format!("{exited}; respawning in 0.2 s (respawn {k} of 2)");
            l.expect(true, &want, |s| s == want).await;
            let new = l.new_pid_of("victim", &pids).await;
            // The new process starts no sooner than the delay after the exit (after the kill).
            assert!(t_kill.elapsed() >= Duration::from_millis(200), "respawned {:?} after the kill", t_kill.elapsed());
            let started = format!("[launch] respawned [victim] pid {new} (respawn {k} of 2): ");
            l.expect(true, &started, |s| s.starts_with(&started)).await;
            assert!(gone(old));
            pids.push(new);
        } else {
            let want = format!("{exited}; respawn_max_retries (2) reached; the launch goes on and will fail");
            l.expect(true, &want, |s| s == want).await;
        }
    }
    // A plain node failing: logged, not restarted, and the others keep running.
    l.out_line("[plain] waiting").await;
    let _w = fifo.release();
    let want = "[launch] node 'plain' exited with exit code 3; the launch goes on and will fail";
    l.expect(true, want, |s| s == want).await;
    assert!(!gone(steady), "steady must survive the other nodes' exits");
    assert!(!l.stderr_has("stopping"), "nothing is stopped: {:#?}", l.seen_err);
    l.signal(libc::SIGINT);
    let st = l.finish().await;
    assert_eq!(st.code(), Some(2), "stderr: {:#?}", l.seen_err);
    l.assert_stderr("SIGINT received: stopping steady (SIGINT");
    l.assert_stderr("error: launch failed: node 'victim' exited with signal 9 (SIGKILL) (and 1 more failure(s) above)");
    assert_eq!(l.seen_err.iter().filter(|s| s.starts_with("[launch] respawned [victim]")).count(), 2);
    assert!(gone(steady) && pids.iter().all(|&p| gone(p)));
}

#[tokio::test]
async fn a_node_ignoring_sigint_is_killed_after_the_grace_period() {
    let spec = fixture("stubborn.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap(), "--grace-ms", "200"]);
    let pid = l.pid_of("stubborn").await;
    l.out_line("[stubborn] ready").await;
    l.signal(libc::SIGTERM);
    let st = l.finish().await;
    assert_eq!(st.code(), Some(0), "stderr: {:#?}", l.seen_err);
    l.assert_stderr("SIGTERM received: stopping stubborn (SIGINT, then SIGKILL after 200 ms)");
    l.assert_stderr("still running 200 ms after SIGINT: sending SIGKILL to stubborn");
    l.assert_stderr("node 'stubborn' stopped (signal 9 (SIGKILL))");
    assert!(gone(pid));
}

#[tokio::test]
async fn on_exit_shutdown_ends_the_launch_with_zero() {
    let fifo = Fifo::new("done");
    let spec = fixture("on_exit.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap(), &fifo.arg()]);
    let steady = l.pid_of("steady").await;
    l.out_line("[steady] ready").await;
    l.out_line("[sim] waiting").await;
    let _w = fifo.release();
    let st = l.finish().await;
    assert_eq!(st.code(), Some(0), "stderr: {:#?}", l.seen_err);
    assert!(l.seen_out.iter().any(|s| s == "[sim] done"), "{:#?}", l.seen_out);
    l.assert_stderr("node 'sim' finished (exit code 0); it is on_exit: shutdown, so the launch ends");
    l.assert_stderr("'sim' exited (on_exit: shutdown): stopping steady");
    l.assert_stderr("node 'steady' stopped");
    assert!(gone(steady));
}

#[tokio::test]
async fn nodes_finishing_with_zero_leave_the_set_and_the_launch_ends_with_the_last() {
    let fifo = Fifo::new("all");
    let spec = fixture("all_done.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap(), &fifo.arg()]);
    l.expect(true, "quick finishing", |s| s == "[launch] node 'quick' finished (exit code 0)").await;
    l.out_line("[last] waiting").await;
    let _w = fifo.release();
    l.out_line("[last] done").await;
    let st = l.finish().await;
    assert_eq!(st.code(), Some(0), "stderr: {:#?}", l.seen_err);
    assert!(l.seen_out.iter().any(|s| s == "[quick] bye"), "{:#?}", l.seen_out);
    l.assert_stderr("node 'last' finished (exit code 0)");
    l.assert_stderr("all nodes have exited");
    assert!(!l.stderr_has("stopping"), "nothing should have been stopped: {:#?}", l.seen_err);
}

#[tokio::test]
async fn spec_errors_start_nothing() {
    // An unknown command-line argument.
    let spec = fixture("fail.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap(), "fifo:=/x", "fifoo:=/y"]);
    let st = l.finish().await;
    assert!(!st.success());
    l.assert_stderr("unknown launch argument 'fifoo' given on the command line");
    l.assert_stderr("declares: fifo");
    assert!(!l.stderr_has("started"), "{:#?}", l.seen_err);

    // A missing executable after a valid node: validated before anything starts.
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let spec = dir.join(format!("launch-missing-{}.yaml", std::process::id()));
    std::fs::write(
        &spec,
        "launch:\n  - node: { exec: sh, name: fine, args: \"-c 'echo pid=$$; exec cat'\" }\n  - node: { exec: no_such_program_for_launch_test }\n",
    )
    .unwrap();
    let mut l = Launch::start(&[spec.to_str().unwrap()]);
    let st = l.finish().await;
    let _ = std::fs::remove_file(&spec);
    assert!(!st.success());
    l.assert_stderr(
        "launch[1].node [no_such_program_for_launch_test]: executable 'no_such_program_for_launch_test' not found",
    );
    assert!(!l.stderr_has("started"), "{:#?}", l.seen_err);
    assert!(l.seen_out.is_empty(), "{:#?}", l.seen_out);
}

#[tokio::test]
async fn dry_run_prints_the_command_lines_only() {
    let spec = fixture("prefix.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap(), "--dry-run"]);
    let st = l.finish().await;
    assert_eq!(st.code(), Some(0), "stderr: {:#?}", l.seen_err);
    assert_eq!(l.seen_out.len(), 2, "{:#?}", l.seen_out);
    assert!(l.seen_out[0].starts_with("[alpha] /"), "{:#?}", l.seen_out);
    assert!(
        l.seen_out[1]
            .ends_with("sh -c 'echo err-$0 >&2; echo pid=$$; echo hello-$0; exec cat' beta --ros-args -r __node:=beta"),
        "{:#?}",
        l.seen_out
    );
    assert!(!l.stderr_has("started"), "{:#?}", l.seen_err);
}
