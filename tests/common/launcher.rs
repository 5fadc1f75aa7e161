//! The `swarm launch` process under test: its stdout and stderr read line by line, waits on lines
//! under a bounded timeout, signals, and the final exit.

use std::process::{ExitStatus, Stdio};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};
use tokio::sync::mpsc::{unbounded_channel, UnboundedReceiver};

/// The longest wait for one line or for the launcher's exit.
pub const WAIT: Duration = Duration::from_secs(30);

/// The launcher under test, with its stdout and stderr read line by line.
pub struct Launch {
    child: Child,
    pub pid: i32,
    out: UnboundedReceiver<String>,
    err: UnboundedReceiver<String>,
    pub seen_out: Vec<String>,
    pub seen_err: Vec<String>,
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
    /// `swarm launch ARGS`.
    pub fn start(args: &[&str]) -> Launch {
        Launch::start_with(args, &[])
    }

    /// `swarm launch ARGS` from the package root with `env` added to the environment.
    pub fn start_with(args: &[&str], env: &[(&str, &str)]) -> Launch {
        let mut child = Command::new(env!("CARGO_BIN_EXE_swarm"))
            .arg("launch")
            .args(args)
            .env_remove("LAUNCH_GRACE_MS")
            .envs(env.iter().copied())
            .current_dir(env!("CARGO_MANIFEST_DIR"))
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
    pub async fn expect(&mut self, stderr: bool, what: &str, pred: impl Fn(&str) -> bool) -> String {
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

    pub async fn out_line(&mut self, exact: &str) -> String {
        self.expect(false, &format!("stdout line {exact:?}"), |l| l == exact).await
    }

    /// Waits for a stdout line `[label] pid=N`, returns N.
    pub async fn pid_of(&mut self, label: &str) -> i32 {
        self.new_pid_of(label, &[]).await
    }

    /// Waits for a stdout line `[label] pid=N` with N not in `old` (a respawned process), returns N.
    pub async fn new_pid_of(&mut self, label: &str, old: &[i32]) -> i32 {
        let p = format!("[{label}] pid=");
        let l = self
            .expect(false, &format!("{p}N, N not in {old:?}"), |l| {
                l.strip_prefix(&p).and_then(|n| n.parse().ok()).is_some_and(|n: i32| !old.contains(&n))
            })
            .await;
        l[p.len()..].parse().unwrap()
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on the launcher we spawned and have not reaped yet.
        assert_eq!(unsafe { libc::kill(self.pid, sig) }, 0);
    }

    /// Waits for the launcher to exit, then for the rest of its output.
    pub async fn finish(&mut self) -> ExitStatus {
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

    pub fn stderr_has(&self, s: &str) -> bool {
        self.seen_err.iter().any(|l| l.contains(s))
    }

    pub fn assert_stderr(&self, s: &str) {
        assert!(self.stderr_has(s), "stderr lacks {s:?}: {:#?}", self.seen_err);
    }
}

/// True if no process `pid` exists (the launcher reaps its children before it exits).
pub fn gone(pid: i32) -> bool {
    // SAFETY: signal 0 only checks for existence.
    let r = unsafe { libc::kill(pid, 0) };
    r != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH)
}
