//! Starting and supervising the processes of a [`LaunchPlan`].
//!
//! * Each node runs in its own process group with stdin an open pipe that is never written (so a
//!   terminal's Ctrl-C reaches only the launcher, which forwards one SIGINT, and programs that read
//!   stdin simply block), stdout and stderr piped. Every line is printed as `[label] line` on the
//!   launcher's stdout / stderr as it arrives. On Linux a node gets SIGTERM if the launcher dies.
//! * SIGINT or SIGTERM to the launcher: SIGINT to every node's process group, then SIGKILL to those
//!   still running after the grace period. A second signal kills at once.
//! * A node exiting non-zero (or by a signal the launcher did not send) on its own stops the others
//!   the same way, and the launch fails naming it. A node exiting 0 leaves the set; the launch ends
//!   when all have exited, or when an `exit_on_done` node exits 0.
//! * Launcher messages go to stderr, prefixed `[launch]`.

use super::{display_command, LaunchPlan, NodeProc};
use anyhow::{anyhow, Result};
use std::io::{IsTerminal, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::process::{ExitStatus, Stdio};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncRead, BufReader};
use tokio::signal::unix::{signal, SignalKind};
use tokio::time::Instant;

/// Default grace period between SIGINT and SIGKILL.
pub const DEFAULT_GRACE: Duration = Duration::from_millis(5000);

#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Time between SIGINT and SIGKILL when stopping.
    pub grace: Duration,
    /// Colour the `[label]` prefixes on stdout / stderr.
    pub color_stdout: bool,
    pub color_stderr: bool,
}

impl RunOptions {
    /// `grace_ms` from the command line, else `LAUNCH_GRACE_MS`, else 5 s; colour when the stream is a
    /// terminal and `NO_COLOR` is unset.
    pub fn from_env(grace_ms: Option<u64>) -> Result<Self> {
        let grace = match grace_ms {
            Some(ms) => Duration::from_millis(ms),
            None => match std::env::var("LAUNCH_GRACE_MS") {
                Ok(s) => Duration::from_millis(
                    s.trim().parse().map_err(|_| anyhow!("LAUNCH_GRACE_MS='{s}': expected milliseconds"))?,
                ),
                Err(_) => DEFAULT_GRACE,
            },
        };
        let color = std::env::var_os("NO_COLOR").is_none();
        Ok(RunOptions {
            grace,
            color_stdout: color && std::io::stdout().is_terminal(),
            color_stderr: color && std::io::stderr().is_terminal(),
        })
    }
}

/// Describes an exit status: `exit code 3`, `signal 9 (SIGKILL)`.
pub fn describe(st: &ExitStatus) -> String {
    if let Some(c) = st.code() {
        format!("exit code {c}")
    } else if let Some(s) = st.signal() {
        format!("signal {s} ({})", signal_name(s))
    } else {
        st.to_string()
    }
}

fn signal_name(s: i32) -> &'static str {
    match s {
        libc::SIGHUP => "SIGHUP",
        libc::SIGINT => "SIGINT",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGILL => "SIGILL",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGKILL => "SIGKILL",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGTERM => "SIGTERM",
        _ => "signal",
    }
}

enum Msg {
    Out(String),
    Err(String),
}

/// Prints on a plain thread so a slow reader of the launcher's output never stalls supervision.
fn printer() -> (std::sync::mpsc::Sender<Msg>, std::thread::JoinHandle<()>) {
    let (tx, rx) = std::sync::mpsc::channel::<Msg>();
    let h = std::thread::spawn(move || {
        for m in rx {
            // A closed stdout/stderr must not kill the launcher: keep supervising, drop the text.
            let _ = match m {
                Msg::Out(s) => writeln!(std::io::stdout().lock(), "{s}"),
                Msg::Err(s) => writeln!(std::io::stderr().lock(), "{s}"),
            };
        }
        let _ = std::io::stdout().flush();
    });
    (tx, h)
}

const COLOURS: [&str; 6] = ["36", "33", "35", "32", "34", "31"];

fn prefix(label: &str, i: usize, colour: bool) -> String {
    if colour {
        format!("\x1b[{}m[{label}]\x1b[0m ", COLOURS[i % COLOURS.len()])
    } else {
        format!("[{label}] ")
    }
}

async fn pump<R: AsyncRead + Unpin>(r: R, prefix: String, tx: std::sync::mpsc::Sender<Msg>, to_err: bool) {
    let mut r = BufReader::new(r);
    let mut buf = Vec::new();
    loop {
        buf.clear();
        match r.read_until(b'\n', &mut buf).await {
            Ok(0) | Err(_) => break,
            Ok(_) => {
                while matches!(buf.last(), Some(b'\n' | b'\r')) {
                    buf.pop();
                }
                let line = format!("{prefix}{}", String::from_utf8_lossy(&buf));
                let _ = tx.send(if to_err { Msg::Err(line) } else { Msg::Out(line) });
            }
        }
    }
}

struct Proc {
    label: String,
    pid: i32,
    running: bool,
    /// Signals the launcher sent to it.
    sent: Vec<i32>,
    exit_on_done: bool,
}

/// Signals a node's process group (falling back to the process if it left its group).
fn send(pid: i32, sig: i32) {
    // SAFETY: kill(2) has no memory-safety preconditions.
    unsafe {
        if libc::kill(-pid, sig) != 0 {
            libc::kill(pid, sig);
        }
    }
}

#[derive(PartialEq)]
enum Why {
    Signal(&'static str),
    Done(String),
    Failed,
}

struct Supervisor {
    procs: Vec<Proc>,
    grace: Duration,
    out: std::sync::mpsc::Sender<Msg>,
    stopping: Option<Why>,
    deadline: Option<Instant>,
    killed: bool,
    /// Failure messages, first = the reason the launch failed.
    failures: Vec<String>,
}

impl Supervisor {
    fn say(&self, s: String) {
        let _ = self.out.send(Msg::Err(format!("[launch] {s}")));
    }

    fn running(&self) -> impl Iterator<Item = &Proc> {
        self.procs.iter().filter(|p| p.running)
    }

    fn stop(&mut self, why: Why) {
        if self.stopping.is_some() {
            return;
        }
        let names: Vec<String> = self.running().map(|p| p.label.clone()).collect();
        if !names.is_empty() {
            let because = match &why {
                Why::Signal(s) => format!("{s} received"),
                Why::Done(n) => format!("'{n}' finished (exit_on_done)"),
                Why::Failed => "a node failed".to_string(),
            };
            self.say(format!(
                "{because}: stopping {} (SIGINT, then SIGKILL after {} ms)",
                names.join(", "),
                self.grace.as_millis()
            ));
        }
        for p in self.procs.iter_mut().filter(|p| p.running) {
            send(p.pid, libc::SIGINT);
            p.sent.push(libc::SIGINT);
        }
        self.stopping = Some(why);
        self.deadline = Some(Instant::now() + self.grace);
    }

    fn kill_rest(&mut self, why: &str) {
        self.killed = true;
        let names: Vec<String> = self.running().map(|p| p.label.clone()).collect();
        if names.is_empty() {
            return;
        }
        self.say(format!("{why}: sending SIGKILL to {}", names.join(", ")));
        for p in self.procs.iter_mut().filter(|p| p.running) {
            send(p.pid, libc::SIGKILL);
            p.sent.push(libc::SIGKILL);
        }
    }

    fn exited(&mut self, i: usize, st: std::io::Result<ExitStatus>) {
        let p = &mut self.procs[i];
        p.running = false;
        let label = p.label.clone();
        let st = match st {
            Ok(st) => st,
            Err(e) => {
                self.failures.push(format!("node '{label}': waiting for it failed: {e}"));
                self.stop(Why::Failed);
                return;
            }
        };
        let desc = describe(&st);
        if !p.sent.is_empty() {
            let ok = st.success() || st.code() == Some(130) || st.signal().is_some_and(|s| p.sent.contains(&s));
            if ok {
                self.say(format!("node '{label}' stopped ({desc})"));
            } else {
                let m = format!("node '{label}' exited with {desc} after SIGINT");
                self.say(m.clone());
                self.failures.push(m);
            }
        } else if st.success() {
            if p.exit_on_done {
                self.say(format!("node '{label}' finished ({desc}); it is exit_on_done, so the launch ends"));
                self.stop(Why::Done(label));
            } else {
                self.say(format!("node '{label}' finished ({desc})"));
            }
        } else {
            let m = format!("node '{label}' exited with {desc}");
            self.say(m.clone());
            self.failures.push(m);
            self.stop(Why::Failed);
        }
    }
}

/// Starts the nodes of `plan` (`programs[i]` is node i's executable) and supervises them until the
/// launch ends. Ok if it ended cleanly; the error names the node that failed.
pub fn run(plan: &LaunchPlan, programs: &[PathBuf], opts: &RunOptions) -> Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let (tx, printer) = printer();
    let r = rt.block_on(supervise(plan, programs, opts, tx));
    drop(rt);
    let _ = printer.join();
    r
}

fn spawn(node: &NodeProc, program: &PathBuf) -> std::io::Result<tokio::process::Child> {
    let mut cmd = tokio::process::Command::new(program);
    cmd.args(&node.args).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).process_group(0);
    for (k, v) in &node.env {
        match v {
            Some(v) => cmd.env(k, v),
            None => cmd.env_remove(k),
        };
    }
    // SAFETY: between fork and exec only async-signal-safe calls (signal(2), prctl(2)).
    unsafe {
        cmd.pre_exec(|| {
            // Signals ignored by whoever started the launcher would stay ignored in the nodes.
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            libc::signal(libc::SIGTERM, libc::SIG_DFL);
            // Tied to the spawning thread: `run` spawns on its calling thread (a current-thread runtime),
            // the launcher's main thread.
            #[cfg(target_os = "linux")]
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    cmd.spawn()
}

async fn supervise(
    plan: &LaunchPlan,
    programs: &[PathBuf],
    opts: &RunOptions,
    out: std::sync::mpsc::Sender<Msg>,
) -> Result<()> {
    // Handlers first, so a signal during start-up is handled (not fatal to the launcher).
    let mut sigint = signal(SignalKind::interrupt())?;
    let mut sigterm = signal(SignalKind::terminate())?;
    let (exit_tx, mut exits) = tokio::sync::mpsc::unbounded_channel::<(usize, std::io::Result<ExitStatus>)>();
    let mut sup = Supervisor {
        procs: Vec::new(),
        grace: opts.grace,
        out: out.clone(),
        stopping: None,
        deadline: None,
        killed: false,
        failures: Vec::new(),
    };
    let mut pumps = Vec::new();
    for (i, (node, program)) in plan.nodes.iter().zip(programs).enumerate() {
        let cmdline = display_command(program, node);
        let mut child = match spawn(node, program) {
            Ok(c) => c,
            Err(e) => {
                let m = format!("node '{}' could not be started ({cmdline}): {e}", node.label);
                sup.say(m.clone());
                sup.failures.push(m);
                sup.stop(Why::Failed);
                break;
            }
        };
        let pid = child.id().map(|p| p as i32).unwrap_or(0);
        sup.say(format!("started [{}] pid {pid}: {cmdline}", node.label));
        if let Some(o) = child.stdout.take() {
            pumps.push(tokio::spawn(pump(o, prefix(&node.label, i, opts.color_stdout), out.clone(), false)));
        }
        if let Some(e) = child.stderr.take() {
            pumps.push(tokio::spawn(pump(e, prefix(&node.label, i, opts.color_stderr), out.clone(), true)));
        }
        let stdin = child.stdin.take();
        let tx = exit_tx.clone();
        tokio::spawn(async move {
            let st = child.wait().await;
            drop(stdin);
            let _ = tx.send((i, st));
        });
        sup.procs.push(Proc {
            label: node.label.clone(),
            pid,
            running: true,
            sent: Vec::new(),
            exit_on_done: node.exit_on_done,
        });
    }
    drop(exit_tx);

    while sup.running().next().is_some() {
        let deadline = sup.deadline.filter(|_| !sup.killed);
        tokio::select! {
            _ = sigint.recv() => {
                if sup.stopping.is_some() { sup.kill_rest("second signal (SIGINT)") } else { sup.stop(Why::Signal("SIGINT")) }
            }
            _ = sigterm.recv() => {
                if sup.stopping.is_some() { sup.kill_rest("second signal (SIGTERM)") } else { sup.stop(Why::Signal("SIGTERM")) }
            }
            Some((i, st)) = exits.recv() => sup.exited(i, st),
            _ = tokio::time::sleep_until(deadline.unwrap_or_else(Instant::now)), if deadline.is_some() => {
                let ms = sup.grace.as_millis();
                sup.kill_rest(&format!("still running {ms} ms after SIGINT"));
            }
        }
    }
    // Let the output of the exited nodes drain; a grandchild still holding a pipe must not hang us.
    let drain = async {
        for p in pumps {
            let _ = p.await;
        }
    };
    let _ = tokio::time::timeout(Duration::from_secs(2), drain).await;
    match sup.failures.first() {
        Some(f) => {
            let more = sup.failures.len() - 1;
            Err(anyhow!(
                "launch failed: {f}{}",
                if more > 0 { format!(" (and {more} more failure(s) above)") } else { String::new() }
            ))
        }
        None => {
            sup.say("all nodes have exited".to_string());
            Ok(())
        }
    }
}
