//! Starting and supervising the processes of a [`LaunchPlan`].
//!
//! * Each node runs in its own process group with stdin an open pipe that is never written (so a
//!   terminal's Ctrl-C reaches only the launcher, which forwards one SIGINT, and programs that read
//!   stdin simply block), stdout and stderr piped. Every line is printed as `[label] line` on the
//!   launcher's stdout / stderr as it arrives. On Linux a node gets SIGTERM if the launcher dies.
//! * What happens on exits, signals and respawn timers is decided by [`Supervisor`] (the rules are
//!   in `supervise.rs`); this shell starts the processes, sends the signals and passes the time.
//! * Launcher messages go to stderr, prefixed `[launch]`.

use super::supervise::{Action, Exit, LauncherSignal, Supervisor};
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
    match exit_of(st) {
        Some(e) => e.describe(),
        None => st.to_string(),
    }
}

fn exit_of(st: &ExitStatus) -> Option<Exit> {
    st.code().map(Exit::Code).or_else(|| st.signal().map(Exit::Signal))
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

/// Signals a node's process group (falling back to the process if it left its group).
fn send(pid: u32, sig: i32) {
    let pid = pid as i32;
    // SAFETY: kill(2) has no memory-safety preconditions.
    unsafe {
        if libc::kill(-pid, sig) != 0 {
            libc::kill(pid, sig);
        }
    }
}

type Exits = tokio::sync::mpsc::UnboundedSender<(usize, std::io::Result<ExitStatus>)>;

/// The shell around [`Supervisor`]: starts processes, pumps their output, delivers exits, signals
/// and time.
struct Shell<'a> {
    plan: &'a LaunchPlan,
    programs: &'a [PathBuf],
    opts: &'a RunOptions,
    out: std::sync::mpsc::Sender<Msg>,
    exits: Exits,
    pumps: Vec<tokio::task::JoinHandle<()>>,
}

impl Shell<'_> {
    fn say(&self, s: &str) {
        let _ = self.out.send(Msg::Err(format!("[launch] {s}")));
    }

    /// Carries out `actions` (and the ones they lead to).
    fn apply(&mut self, sup: &mut Supervisor, mut actions: Vec<Action>) {
        while !actions.is_empty() {
            let mut next = Vec::new();
            for a in actions {
                match a {
                    Action::Say(s) => self.say(&s),
                    Action::Signal(i, sig) => {
                        if let Some(pid) = sup.pid(i) {
                            send(pid, sig);
                        }
                    }
                    Action::Spawn(i) => next.extend(self.spawn(sup, i)),
                }
            }
            actions = next;
        }
    }

    fn spawn(&mut self, sup: &mut Supervisor, i: usize) -> Vec<Action> {
        let (node, program) = (&self.plan.nodes[i], &self.programs[i]);
        let cmdline = display_command(program, node);
        let mut child = match spawn(node, program) {
            Ok(c) => c,
            Err(e) => return sup.spawn_failed(i, &cmdline, &e.to_string(), Instant::now().into_std()),
        };
        let pid = child.id().unwrap_or(0);
        // Finished pumps are dropped, so respawning for hours keeps this list short.
        self.pumps.retain(|p| !p.is_finished());
        if let Some(o) = child.stdout.take() {
            self.pumps.push(tokio::spawn(pump(
                o,
                prefix(&node.label, i, self.opts.color_stdout),
                self.out.clone(),
                false,
            )));
        }
        if let Some(e) = child.stderr.take() {
            self.pumps.push(tokio::spawn(pump(
                e,
                prefix(&node.label, i, self.opts.color_stderr),
                self.out.clone(),
                true,
            )));
        }
        let stdin = child.stdin.take();
        let tx = self.exits.clone();
        tokio::spawn(async move {
            let st = child.wait().await;
            drop(stdin);
            let _ = tx.send((i, st));
        });
        sup.started(i, pid, &cmdline)
    }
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
    let mut sup = Supervisor::new(plan.nodes.iter().map(|n| (n.label.clone(), n.policy.clone())), opts.grace);
    let mut shell = Shell { plan, programs, opts, out, exits: exit_tx, pumps: Vec::new() };
    let first = sup.start();
    shell.apply(&mut sup, first);
    while !sup.finished() {
        let deadline = sup.next_deadline().map(Instant::from_std);
        let actions = tokio::select! {
            _ = sigint.recv() => sup.signal(LauncherSignal::Int, Instant::now().into_std()),
            _ = sigterm.recv() => sup.signal(LauncherSignal::Term, Instant::now().into_std()),
            Some((i, st)) = exits.recv() => {
                let now = Instant::now().into_std();
                match st {
                    Ok(st) => match exit_of(&st) {
                        Some(e) => sup.exited(i, e, now),
                        None => sup.wait_failed(i, &format!("unknown exit status {st}"), now),
                    },
                    Err(e) => sup.wait_failed(i, &e.to_string(), now),
                }
            }
            _ = tokio::time::sleep_until(deadline.unwrap_or_else(Instant::now)), if deadline.is_some() => {
                sup.tick(Instant::now().into_std())
            }
        };
        shell.apply(&mut sup, actions);
    }
    // Let the output of the exited nodes drain; a grandchild still holding a pipe must not hang us.
    let drain = async {
        for p in shell.pumps.drain(..) {
            let _ = p.await;
        }
    };
    let _ = tokio::time::timeout(Duration::from_secs(2), drain).await;
    match sup.outcome() {
        Err(f) => Err(anyhow!("launch failed: {f}")),
        Ok(()) => {
            shell.say("all nodes have exited");
            Ok(())
        }
    }
}
