//! `swarm launch` supervision, end to end: the built `swarm` binary runs fixture specs whose nodes
//! are `sh` one-liners. Every wait is on an event (a line printed, the launcher exiting) under a
//! bounded timeout; nothing sleeps to synchronise. Nodes that must act later block on a FIFO the
//! test writes into, nodes that must live until stopped `exec cat` on the stdin pipe the launcher
//! never writes.

use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};
use tokio::sync::mpsc::{unbounded_channel, UnboundedReceiver};

const WAIT: Duration = Duration::from_secs(30);

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/launch").join(name)
}

/// The launcher under test, with its stdout and stderr read line by line.
struct Launch {
    child: Child,
    pid: i32,
    out: UnboundedReceiver<String>,
    err: UnboundedReceiver<String>,
    seen_out: Vec<String>,
    seen_err: Vec<String>,
}

fn lines<R: tokio::io::AsyncRead + Unpin + Send + 'static>(r: R) -> UnboundedReceiver<String> {
    let (tx, rx) = unbounded_channel();
    tokio::spawn(async move {
        let mut l = BufReader::new(r).lines();
        while let Ok(Some(line)) = l.next_line().await {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

impl Launch {
    fn start(args: &[&str]) -> Launch {
        let mut child = Command::new(env!("CARGO_BIN_EXE_swarm"))
            .arg("launch")
            .args(args)
            .env_remove("LAUNCH_GRACE_MS")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .kill_on_drop(true)
            .spawn()
            .expect("spawn swarm");
        let pid = child.id().unwrap() as i32;
        let out = lines(child.stdout.take().unwrap());
        let err = lines(child.stderr.take().unwrap());
        Launch { child, pid, out, err, seen_out: Vec::new(), seen_err: Vec::new() }
    }

    /// Waits for a stdout (`stderr == false`) or stderr line satisfying `pred` (already seen, or yet to
    /// come: lines of different nodes interleave in any order); returns it.
    async fn expect(&mut self, stderr: bool, what: &str, pred: impl Fn(&str) -> bool) -> String {
        let (rx, seen) = if stderr { (&mut self.err, &mut self.seen_err) } else { (&mut self.out, &mut self.seen_out) };
        if let Some(l) = seen.iter().find(|l| pred(l)) {
            return l.clone();
        }
        let found = tokio::time::timeout(WAIT, async {
            while let Some(l) = rx.recv().await {
                seen.push(l.clone());
                if pred(&l) {
                    return Some(l);
                }
            }
            None
        })
        .await;
        match found {
            Ok(Some(l)) => l,
            Ok(None) => panic!(
                "the launcher closed {} before {what}; seen: {seen:#?}",
                if stderr { "stderr" } else { "stdout" }
            ),
            Err(_) => panic!("timed out waiting for {what}; seen: {seen:#?}"),
        }
    }

    async fn out_line(&mut self, exact: &str) -> String {
        self.expect(false, &format!("stdout line {exact:?}"), |l| l == exact).await
    }

    /// Waits for a stdout line `[label] pid=N`, returns N.
    async fn pid_of(&mut self, label: &str) -> i32 {
        let p = format!("[{label}] pid=");
        let l = self.expect(false, &format!("{p}N"), |l| l.starts_with(&p)).await;
        l[p.len()..].parse().unwrap()
    }

    fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on the launcher we spawned and have not reaped yet.
        assert_eq!(unsafe { libc::kill(self.pid, sig) }, 0);
    }

    /// Waits for the launcher to exit, then for the rest of its output.
    async fn finish(&mut self) -> ExitStatus {
        let st = match tokio::time::timeout(WAIT, self.child.wait()).await {
            Ok(st) => st.unwrap(),
            Err(_) => {
                let _ = self.child.kill().await;
                panic!(
                    "the launcher did not exit within {WAIT:?}; stdout {:#?} stderr {:#?}",
                    self.seen_out, self.seen_err
                )
            }
        };
        for (rx, seen) in [(&mut self.out, &mut self.seen_out), (&mut self.err, &mut self.seen_err)] {
            while let Ok(Some(l)) = tokio::time::timeout(WAIT, rx.recv()).await {
                seen.push(l);
            }
        }
        st
    }

    fn stderr_has(&self, s: &str) -> bool {
        self.seen_err.iter().any(|l| l.contains(s))
    }

    fn assert_stderr(&self, s: &str) {
        assert!(self.stderr_has(s), "stderr lacks {s:?}: {:#?}", self.seen_err);
    }
}

/// True if no process `pid` exists (the launcher reaps its children before it exits).
fn gone(pid: i32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    let r = unsafe { libc::kill(pid, 0) };
    r != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH)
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
async fn a_failing_node_stops_the_others_and_fails_the_launch_naming_it() {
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
    l.assert_stderr("[launch] node 'bad' exited with exit code 3");
    l.assert_stderr("error: launch failed: node 'bad' exited with exit code 3");
    l.assert_stderr("node 'steady' stopped");
    assert!(gone(steady), "steady still runs");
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
async fn exit_on_done_ends_the_launch_with_zero() {
    let fifo = Fifo::new("done");
    let spec = fixture("exit_on_done.yaml");
    let mut l = Launch::start(&[spec.to_str().unwrap(), &fifo.arg()]);
    let steady = l.pid_of("steady").await;
    l.out_line("[steady] ready").await;
    l.out_line("[sim] waiting").await;
    let _w = fifo.release();
    let st = l.finish().await;
    assert_eq!(st.code(), Some(0), "stderr: {:#?}", l.seen_err);
    assert!(l.seen_out.iter().any(|s| s == "[sim] done"), "{:#?}", l.seen_out);
    l.assert_stderr("node 'sim' finished (exit code 0); it is exit_on_done, so the launch ends");
    l.assert_stderr("'sim' finished (exit_on_done): stopping steady");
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
