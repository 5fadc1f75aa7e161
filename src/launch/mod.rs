//! `swarm launch`: a process launcher for specs in (a subset of) the ROS 2 YAML launch format.
//!
//! * [`load`] / [`parse_str`] read a spec, apply the command line's `name:=value` arguments, evaluate
//!   every substitution and validate every entry, giving a [`LaunchPlan`]: one [`NodeProc`] (label,
//!   executable name, argv, environment) per node, in order. Nothing is started by these.
//! * [`resolve_programs`] finds each node's executable (the directory of the running `swarm`, then
//!   `$PATH`).
//! * [`run::run`] starts and supervises the processes by the rules of [`supervise::Supervisor`].
//!
//! The supported subset and its limits are documented in `docs/launch.md`, supervision in
//! `docs/launch-spec-format.md`.
//!
//! Bounds: a spec's size, YAML nesting, substitution nesting and expanded text, the number of entries
//! walked and of nodes are all limited (the `MAX_*` constants), so that any input is accepted or
//! rejected within bounded time and memory, with an error naming the entry and the size it implies.

pub mod run;
mod spec;
pub mod subst;
pub mod supervise;
mod yaml_scan;

pub use subst::{MAX_SUBST_DEPTH, MAX_VALUE_BYTES};

/// The largest spec file.
pub const MAX_SPEC_BYTES: usize = 4 << 20;
/// The deepest nesting of YAML maps and lists in a spec.
pub const MAX_YAML_DEPTH: usize = 32;
/// Entries walked in all (each `for_each` value walks its children anew).
pub const MAX_ENTRIES: usize = 10_000;
/// Nodes in one plan.
pub const MAX_NODES: usize = 1_000;
/// Values of one `for_each`.
pub const MAX_FOR_EACH_VALUES: usize = 1_000;
/// Text substituted in all (each evaluated field's source plus result, per `for_each` value).
pub const MAX_EXPANDED_BYTES: usize = 16 << 20;
/// The largest config file read by `$(scenario_robots ...)` / `$(allocation_regions ...)`.
pub const MAX_CONFIG_BYTES: u64 = 4 << 20;

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// One process to start.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeProc {
    /// The log prefix: the node's `name`, else the executable's file name, made unique with `-2`, `-3`…
    pub label: String,
    /// Where in the spec the node is, e.g. `launch[3].group[1].node`.
    pub entry: String,
    /// `pkg` as written (recorded only: executables are not looked up by package).
    pub pkg: Option<String>,
    /// `exec` after substitution: a file name to search for, or a path if it contains `/`.
    pub exec: String,
    /// `name` (→ `-r __node:=NAME`).
    pub name: Option<String>,
    /// The resolved absolute namespace (→ `-r __ns:=NS`), if the node or an enclosing group set one.
    pub namespace: Option<String>,
    /// The arguments after the program: `args` split, then `--ros-args ...` if there is anything for it.
    pub args: Vec<String>,
    /// Environment changes in order: `Some(v)` sets, `None` removes (from `set_env`, `unset_env`, node `env`).
    pub env: Vec<(String, Option<String>)>,
    /// What the launcher does when the node exits on its own (`respawn`, `respawn_delay`,
    /// `respawn_max_retries`, `on_exit`).
    pub policy: supervise::Policy,
}

/// A validated spec.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchPlan {
    pub file: PathBuf,
    /// Declared arguments with their values (command line or default), in declaration order.
    pub args: Vec<(String, String)>,
    pub nodes: Vec<NodeProc>,
}

/// Parses command-line launch arguments: each must be `name:=value` (the value may be empty).
pub fn parse_cli_args(args: &[String]) -> Result<Vec<(String, String)>> {
    let mut out: Vec<(String, String)> = Vec::new();
    for a in args {
        let Some((name, value)) = a.split_once(":=") else {
            bail!("launch argument '{a}' must be written name:=value");
        };
        if name.is_empty() || name.chars().any(|c| c.is_whitespace() || c == '=' || c == ':') {
            bail!("launch argument '{a}': '{name}' is not a valid argument name (expected name:=value)");
        }
        if out.iter().any(|(n, _)| n == name) {
            bail!("launch argument '{name}' given twice on the command line");
        }
        out.push((name.to_string(), value.to_string()));
    }
    Ok(out)
}

/// Parses the spec text `text` (read from `file`, used in messages and for `$(dirname)`) with the
/// command-line arguments `cli` and the environment lookup `env`.
pub fn parse_str(
    text: &str,
    file: &Path,
    cli: &[(String, String)],
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<LaunchPlan> {
    if text.len() > MAX_SPEC_BYTES {
        bail!("{}: the spec is {} bytes, above the limit of {MAX_SPEC_BYTES}", file.display(), text.len());
    }
    // The token pre-pass counts the top-level map as 1, the value check below as 0.
    if let Some((line, col)) = yaml_scan::too_deep(text, MAX_YAML_DEPTH + 1) {
        bail!("{}:{line}:{col}: YAML nested more than {MAX_YAML_DEPTH} levels deep", file.display());
    }
    let doc: serde_norway::Value =
        serde_norway::from_str(text).with_context(|| format!("{}: not valid YAML", file.display()))?;
    spec::check_depth(&doc, MAX_YAML_DEPTH).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    spec::Walker::new(file, env).top(&doc, cli)
}

/// Parses spec bytes: [`parse_str`] after checking the size and the encoding (an encoding error names
/// its line and column).
pub fn parse_bytes(
    bytes: &[u8],
    file: &Path,
    cli: &[(String, String)],
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<LaunchPlan> {
    if bytes.len() > MAX_SPEC_BYTES {
        bail!("{}: the spec is {} bytes, above the limit of {MAX_SPEC_BYTES}", file.display(), bytes.len());
    }
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let good = &bytes[..e.valid_up_to()];
        let line = good.iter().filter(|&&b| b == b'\n').count() + 1;
        let col = good.len() - good.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1) + 1;
        anyhow::anyhow!("{}:{line}:{col}: not valid UTF-8 (byte {})", file.display(), e.valid_up_to())
    })?;
    parse_str(text, file, cli, env)
}

/// Reads and parses the spec at `file` against the process environment (a file above
/// [`MAX_SPEC_BYTES`], or one that is not a regular file, is refused before it is read).
pub fn load(file: &Path, cli: &[(String, String)]) -> Result<LaunchPlan> {
    use std::io::Read;
    let f = std::fs::File::open(file).with_context(|| format!("reading launch spec {}", file.display()))?;
    let meta = f.metadata().with_context(|| format!("reading launch spec {}", file.display()))?;
    if !meta.is_file() {
        bail!("launch spec {} is not a regular file", file.display());
    }
    if meta.len() > MAX_SPEC_BYTES as u64 {
        bail!("{}: the spec is {} bytes, above the limit of {MAX_SPEC_BYTES}", file.display(), meta.len());
    }
    let mut bytes = Vec::new();
    f.take(MAX_SPEC_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("reading launch spec {}", file.display()))?;
    parse_bytes(&bytes, file, cli, &|k| std::env::var(k).ok())
}

/// Where executables are searched: the directory of the running binary, then each `$PATH` entry.
pub fn search_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(d) = std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)) {
        dirs.push(d);
    }
    if let Some(path) = std::env::var_os("PATH") {
        dirs.extend(std::env::split_paths(&path).filter(|p| !p.as_os_str().is_empty()));
    }
    dirs
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// Finds each node's executable: an `exec` containing `/` is a path (relative to the working
/// directory); otherwise the first executable file of that name in `dirs`.
pub fn resolve_programs(plan: &LaunchPlan, dirs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    plan.nodes
        .iter()
        .map(|n| {
            if n.exec.contains('/') {
                let p = PathBuf::from(&n.exec);
                if !is_executable(&p) {
                    bail!("{}: {} [{}]: '{}' is not an executable file", plan.file.display(), n.entry, n.label, n.exec);
                }
                return Ok(p);
            }
            dirs.iter().map(|d| d.join(&n.exec)).find(|p| is_executable(p)).with_context(|| {
                format!(
                    "{}: {} [{}]: executable '{}' not found in {} (the swarm binary's directory, then $PATH)",
                    plan.file.display(),
                    n.entry,
                    n.label,
                    n.exec,
                    dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(":")
                )
            })
        })
        .collect()
}

/// The command line of a node as it would be typed in a shell (for display).
pub fn display_command(program: &Path, node: &NodeProc) -> String {
    let mut parts: Vec<String> = node
        .env
        .iter()
        .map(|(k, v)| match v {
            Some(v) => format!("{k}={}", subst::shell_quote(v)),
            None => format!("-u {k}"),
        })
        .collect();
    if !parts.is_empty() {
        parts.insert(0, "env".to_string());
    }
    parts.push(subst::shell_quote(&program.display().to_string()));
    parts.extend(node.args.iter().map(|a| subst::shell_quote(a)));
    parts.join(" ")
}
