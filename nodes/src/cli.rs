//! Command-line pieces shared by the five binaries: the scenario selection, `--ros-args`,
//! `ROS_DOMAIN_ID`, logging and signals.

use crate::error::NodeError;
use std::path::PathBuf;

/// The common scenario selection every node takes, so each can derive the same layer-1 plan.
#[derive(clap::Args, Clone, Debug)]
pub struct ScenarioArgs {
    /// Scenario file (e.g. config/paper.yaml).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Scenario name from the config's `scenarios` list.
    #[arg(long, value_name = "NAME")]
    pub scenario: String,
    /// ℓ, the number of regions (default: the config's allocation.regions).
    #[arg(long, value_name = "L")]
    pub regions: Option<usize>,
    /// Index of the base-station set ("start"), 0-based like the run records.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub start: usize,
}

/// What `--ros-args` set.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RosArgs {
    /// `-p use_sim_time:=true|false`.
    pub use_sim_time: bool,
    /// `-r __ns:=/x`.
    pub namespace: Option<String>,
    /// `-r __node:=name` (or `__name`).
    pub node_name: Option<String>,
    /// Every other `-p name:=value`, in order; the node's [`crate::params::ParamTable`] checks
    /// the names and parses the values.
    pub params: Vec<(String, String)>,
    /// `-e/--enclave /path`: the DDS Security enclave (see [`crate::security`]).
    pub enclave: Option<String>,
}

impl RosArgs {
    /// The node's namespace and name, with the remaps applied over the defaults.
    pub fn node_name(&self, default_ns: &str, default_name: &str) -> (String, String) {
        (
            self.namespace.clone().unwrap_or_else(|| default_ns.to_owned()),
            self.node_name.clone().unwrap_or_else(|| default_name.to_owned()),
        )
    }
}

/// Splits `argv` at `--ros-args`: (program arguments, ROS arguments). A `--` ends the ROS
/// arguments; what follows goes back to the program.
pub fn split_ros_args(argv: Vec<String>) -> (Vec<String>, Vec<String>) {
    let mut prog = Vec::new();
    let mut ros = Vec::new();
    let mut in_ros = false;
    for a in argv {
        if a == "--ros-args" {
            in_ros = true;
        } else if in_ros && a == "--" {
            in_ros = false;
        } else if in_ros {
            ros.push(a);
        } else {
            prog.push(a);
        }
    }
    (prog, ros)
}

/// Parses the arguments after `--ros-args`: `-p/--param name:=value` (`use_sim_time` here, the
/// rest into [`RosArgs::params`] for the node's parameter table),
/// `-r/--remap __ns:=/x | __node:=y | __name:=y`, `-e/--enclave /name`, and the logging flags `--log-level L`,
/// `--enable-rosout-logs`, `--disable-rosout-logs`, `--disable-stdout-logs` (accepted; logging
/// is `RUST_LOG`). Everything else is an error.
pub fn parse_ros_args(args: &[String]) -> Result<RosArgs, NodeError> {
    let mut out = RosArgs::default();
    let mut it = args.iter();
    let usage = |m: String| Err(NodeError::Usage(format!("--ros-args: {m}")));
    while let Some(a) = it.next() {
        match a.as_str() {
            "-p" | "--param" => {
                let Some(kv) = it.next() else { return usage(format!("{a} needs name:=value")) };
                let Some((name, value)) = kv.split_once(":=") else {
                    return usage(format!("{a} {kv}: expected name:=value"));
                };
                let valid = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
                    && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.');
                if !valid {
                    return usage(format!("{a} {kv}: '{name}' is not a parameter name"));
                }
                if name != "use_sim_time" {
                    out.params.push((name.to_owned(), value.to_owned()));
                } else {
                    out.use_sim_time = match value.trim() {
                        "true" | "True" | "TRUE" => true,
                        "false" | "False" | "FALSE" => false,
                        v => return usage(format!("use_sim_time:={v}: expected true or false")),
                    };
                }
            }
            "-r" | "--remap" => {
                let Some(kv) = it.next() else { return usage(format!("{a} needs from:=to")) };
                let Some((from, to)) = kv.split_once(":=") else {
                    return usage(format!("{a} {kv}: expected from:=to"));
                };
                match from {
                    "__ns" => {
                        let ns = if to.starts_with('/') { to.to_owned() } else { format!("/{to}") };
                        let ns = if ns.len() > 1 { ns.trim_end_matches('/').to_owned() } else { ns };
                        if ns != "/" && ros2_client::Name::new(&ns, "x").is_err() {
                            return usage(format!("__ns:={to}: not a valid namespace"));
                        }
                        out.namespace = Some(ns);
                    }
                    "__node" | "__name" => {
                        if ros2_client::NodeName::new("/", to).is_err() {
                            return usage(format!("{from}:={to}: not a valid node name"));
                        }
                        out.node_name = Some(to.to_owned());
                    }
                    _ => {
                        return usage(format!(
                            "remapping '{from}' is not supported (topic names are fixed; only __ns and __node)"
                        ))
                    }
                }
            }
            "-e" | "--enclave" => {
                let Some(e) = it.next() else { return usage(format!("{a} needs an enclave name")) };
                if let Err(m) = crate::keystore::check_enclave_name(e) {
                    return usage(m.to_string());
                }
                out.enclave = Some(e.clone());
            }
            "--log-level" => {
                if it.next().is_none() {
                    return usage("--log-level needs a level".into());
                }
            }
            "--enable-rosout-logs" | "--disable-rosout-logs" | "--disable-stdout-logs" | "--enable-stdout-logs" => {}
            other => return usage(format!("unexpected argument '{other}'")),
        }
    }
    Ok(out)
}

/// `ROS_DOMAIN_ID` (unset or empty: 0). ros2-client's `Context::new()` ignores it, so every node
/// reads it here and passes it to `ContextOptions::domain_id`.
pub fn domain_id_from_env() -> Result<u16, NodeError> {
    parse_domain_id(std::env::var("ROS_DOMAIN_ID").ok().as_deref())
}

/// Parses a `ROS_DOMAIN_ID` value: an integer 0..=232.
pub fn parse_domain_id(v: Option<&str>) -> Result<u16, NodeError> {
    match v.map(str::trim) {
        None | Some("") => Ok(0),
        Some(s) => match s.parse::<u16>() {
            Ok(d) if d <= 232 => Ok(d),
            _ => Err(NodeError::Usage(format!("ROS_DOMAIN_ID='{s}': expected an integer from 0 to 232"))),
        },
    }
}

/// `ROS_AUTOMATIC_DISCOVERY_RANGE`, as far as RustDDS can apply it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// `SUBNET`, `SYSTEM_DEFAULT` or unset: multicast on every interface.
    Subnet,
    /// `LOCALHOST`: only this host's participants are found (with no static peers, every
    /// interface but loopback is left out of multicast and of the advertised locators).
    Localhost,
}

/// The discovery settings of ROS 2 Jazzy's environment.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Discovery {
    pub range: DiscoveryRange,
    /// `ROS_STATIC_PEERS`: hosts that also get SPDP by unicast.
    pub peers: Vec<std::net::IpAddr>,
}

/// The discovery settings of ROS 2 Jazzy's environment: `ROS_STATIC_PEERS` (addresses or host
/// names, `;`-separated) gets SPDP sent to those hosts by unicast, so nodes there are found
/// without multicast; `ROS_AUTOMATIC_DISCOVERY_RANGE` `SUBNET`, `SYSTEM_DEFAULT` or unset:
/// multicast on every interface; `LOCALHOST`: this host only (see docs/deploy.md); `OFF` is
/// refused, as a node of this system that discovers nobody cannot work.
pub fn discovery_from_env() -> Result<Discovery, NodeError> {
    parse_discovery(
        std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE").ok().as_deref(),
        std::env::var("ROS_STATIC_PEERS").ok().as_deref(),
        |host| {
            use std::net::ToSocketAddrs;
            (host, 0).to_socket_addrs().map(|a| a.map(|a| a.ip()).collect()).unwrap_or_default()
        },
    )
}

/// Parses the two discovery variables (`resolve`: a host name's addresses); errors name the
/// variable and the entry.
pub fn parse_discovery(
    range: Option<&str>,
    peers: Option<&str>,
    resolve: impl Fn(&str) -> Vec<std::net::IpAddr>,
) -> Result<Discovery, NodeError> {
    let range = match range.map(str::trim) {
        None | Some("") | Some("SUBNET") | Some("SYSTEM_DEFAULT") => DiscoveryRange::Subnet,
        Some("LOCALHOST") => DiscoveryRange::Localhost,
        Some("OFF") => {
            return Err(NodeError::Usage(
                "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: a node of this system must discover the others \
                 (use SUBNET, or ROS_STATIC_PEERS with LOCALHOST)"
                    .into(),
            ))
        }
        Some(o) => {
            return Err(NodeError::Usage(format!(
                "ROS_AUTOMATIC_DISCOVERY_RANGE='{o}': expected SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT"
            )))
        }
    };
    let mut out = Vec::new();
    for (i, e) in peers.unwrap_or("").split(';').map(str::trim).enumerate() {
        if e.is_empty() {
            continue;
        }
        if i >= 64 {
            return Err(NodeError::Usage("ROS_STATIC_PEERS: more than 64 entries".into()));
        }
        let ips: Vec<std::net::IpAddr> = match e.parse::<std::net::IpAddr>() {
            Ok(ip) => vec![ip],
            Err(_) => resolve(e).into_iter().filter(|ip| ip.is_ipv4()).collect(),
        };
        if ips.is_empty() {
            return Err(NodeError::Usage(format!(
                "ROS_STATIC_PEERS: entry {} '{e}' is neither an IP address nor a host name with an IPv4 address",
                i + 1
            )));
        }
        for ip in ips {
            if !out.contains(&ip) {
                out.push(ip);
            }
        }
    }
    Ok(Discovery { range, peers: out })
}

/// env_logger from `RUST_LOG`, default `info` (ros2-client/RustDDS at `warn`; ros2-client's
/// ROS_DISTRO notice silenced). Rate-limited (one line per [`SECURITY_NOISE_EVERY`], with the count
/// of the others): RustDDS's security lines about a participant's own endpoints ("incompatible
/// security" for its own builtin endpoints, no crypto handle for its own writer/reader pairs) and
/// about samples sent before the key exchange with a new peer finished; hundreds of them at every
/// secured start-up.
pub fn init_logging() {
    let env = env_logger::Env::default()
        .default_filter_or("info,rustdds=warn,ros2_client=warn,ros2_client::distributions=error");
    let inner = env_logger::Builder::from_env(env).format_timestamp_millis().build();
    let level = inner.filter();
    if log::set_boxed_logger(Box::new(SecurityNoise::new(inner))).is_ok() {
        log::set_max_level(level);
    }
}

/// At most one RustDDS security start-up line this often (see [`init_logging`]).
pub const SECURITY_NOISE_EVERY: std::time::Duration = std::time::Duration::from_secs(10);

/// Whether a RustDDS line is one of the security start-up lines [`init_logging`] rate-limits.
fn is_security_noise(target: &str, msg: &str) -> bool {
    target.starts_with("rustdds")
        && (msg.contains("have incompatible security, ignoring the remote")
            || msg.contains("Could not find a remote EndpointCryptoHandle")
            || msg.contains("Could not find EndpointSecurityAttributes for remote")
            || msg.contains("Received handshake message that is not related to the message that we have sent"))
}

/// Rate-limits RustDDS's security start-up lines (see [`init_logging`]).
struct SecurityNoise {
    inner: env_logger::Logger,
    /// When the last security line went out, and how many were dropped since.
    noise: std::sync::Mutex<(Option<std::time::Instant>, u64)>,
}

impl SecurityNoise {
    fn new(inner: env_logger::Logger) -> SecurityNoise {
        SecurityNoise { inner, noise: std::sync::Mutex::new((None, 0)) }
    }
}

impl log::Log for SecurityNoise {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        self.inner.enabled(m)
    }
    fn log(&self, r: &log::Record<'_>) {
        if !self.inner.enabled(r.metadata()) {
            return;
        }
        let msg = r.args().to_string();
        if is_security_noise(r.target(), &msg) {
            let mut n = self.noise.lock().unwrap_or_else(|e| e.into_inner());
            let now = std::time::Instant::now();
            if n.0.is_some_and(|t| now.duration_since(t) < SECURITY_NOISE_EVERY) {
                n.1 += 1;
                return;
            }
            let dropped = std::mem::replace(&mut *n, (Some(now), 0)).1;
            drop(n);
            let line = format!(
                "{msg} [DDS Security start-up line, at most one per {} s; {dropped} similar dropped]",
                SECURITY_NOISE_EVERY.as_secs()
            );
            return self
                .inner
                .log(&log::Record::builder().level(r.level()).target(r.target()).args(format_args!("{line}")).build());
        }
        self.inner.log(r)
    }
    fn flush(&self) {
        self.inner.flush()
    }
}

/// Resolves when Ctrl-C (SIGINT) or SIGTERM arrives.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// The value of a renamed flag: the new spelling's, else the old one's with a one-line
/// deprecation warning on stderr (clap's `conflicts_with` rejects both given at once).
pub fn renamed<T>(program: &str, new_flag: &str, new: Option<T>, old_flag: &str, old: Option<T>) -> Option<T> {
    if new.is_some() {
        return new;
    }
    if old.is_some() {
        eprintln!("{program}: warning: {old_flag} is deprecated and will be removed; use {new_flag}");
    }
    old
}

/// Parses the program's own flags with clap (exit 2 with clap's message on error, 0 for
/// `--help`), then `--ros-args` (exit 2 on error).
pub fn parse_or_exit<C: clap::Parser>(argv: Vec<String>) -> (C, RosArgs) {
    let (prog, ros) = split_ros_args(argv);
    let cli = C::try_parse_from(prog).unwrap_or_else(|e| e.exit());
    let ros = parse_ros_args(&ros).unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(2)
    });
    (cli, ros)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discovery_variables_give_the_static_peers_or_an_error_naming_the_variable() {
        let none = |_: &str| Vec::new();
        let ip = |s: &str| s.parse::<std::net::IpAddr>().unwrap();
        assert_eq!(
            parse_discovery(None, None, none).unwrap(),
            Discovery { range: DiscoveryRange::Subnet, peers: vec![] }
        );
        assert_eq!(parse_discovery(Some(" LOCALHOST "), None, none).unwrap().range, DiscoveryRange::Localhost);
        assert_eq!(parse_discovery(Some("SYSTEM_DEFAULT"), None, none).unwrap().range, DiscoveryRange::Subnet);
        assert_eq!(
            parse_discovery(Some("LOCALHOST"), Some("10.0.0.2; 10.0.0.3;;10.0.0.2"), none).unwrap().peers,
            vec![ip("10.0.0.2"), ip("10.0.0.3")],
            "trimmed, empty entries skipped, duplicates once"
        );
        let named =
            parse_discovery(
                Some("SUBNET"),
                Some("ground"),
                |h| if h == "ground" { vec![ip("10.1.2.3")] } else { vec![] },
            );
        assert_eq!(named.unwrap().peers, vec![ip("10.1.2.3")]);
        let e = parse_discovery(None, Some("10.0.0.2;no-such-host"), none).unwrap_err().to_string();
        assert!(e.contains("ROS_STATIC_PEERS") && e.contains("entry 2 'no-such-host'"), "{e}");
        let e = parse_discovery(Some("WIDE"), None, none).unwrap_err().to_string();
        assert!(e.contains("ROS_AUTOMATIC_DISCOVERY_RANGE='WIDE'"), "{e}");
        assert!(parse_discovery(Some("OFF"), None, none).unwrap_err().to_string().contains("OFF"));
    }

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn split_at_ros_args_and_double_dash() {
        let (p, r) = split_ros_args(s(&["prog", "--robot", "1", "--ros-args", "-p", "use_sim_time:=true", "--", "-v"]));
        assert_eq!(p, s(&["prog", "--robot", "1", "-v"]));
        assert_eq!(r, s(&["-p", "use_sim_time:=true"]));
    }

    #[test]
    fn ros_args_apply_sim_time_namespace_and_name() {
        let r = parse_ros_args(&s(&[
            "-p",
            "use_sim_time:=True",
            "-r",
            "__ns:=/robot_3/",
            "-r",
            "__node:=ctl",
            "--log-level",
            "debug",
        ]))
        .unwrap();
        assert!(r.use_sim_time);
        assert!(r.params.is_empty());
        assert_eq!(r.namespace.as_deref(), Some("/robot_3"));
        assert_eq!(r.node_name.as_deref(), Some("ctl"));
        assert_eq!(r.node_name("/", "x"), ("/robot_3".to_owned(), "ctl".to_owned()));
        assert_eq!(RosArgs::default().node_name("/a", "b"), ("/a".to_owned(), "b".to_owned()));
        let r2 = parse_ros_args(&s(&["-p", "approach_gain_per_s:=2.0", "--param", "rate_hz:=10"])).unwrap();
        assert_eq!(r2.params, vec![("approach_gain_per_s".into(), "2.0".into()), ("rate_hz".into(), "10".into())]);
    }

    #[test]
    fn ros_args_errors_are_clear() {
        let e = parse_ros_args(&s(&["-p", "max speed:=2"])).unwrap_err().to_string();
        assert!(e.contains("'max speed' is not a parameter name"), "{e}");
        let e = parse_ros_args(&s(&["-p", "use_sim_time:=yes"])).unwrap_err().to_string();
        assert!(e.contains("expected true or false"), "{e}");
        let e = parse_ros_args(&s(&["-r", "/cmd_vel:=/x"])).unwrap_err().to_string();
        assert!(e.contains("not supported"), "{e}");
        let e = parse_ros_args(&s(&["-r", "__node:=bad name"])).unwrap_err().to_string();
        assert!(e.contains("not a valid node name"), "{e}");
        assert!(parse_ros_args(&s(&["-p"])).is_err());
        assert!(parse_ros_args(&s(&["--frobnicate"])).is_err());
    }

    #[test]
    fn rustdds_security_start_up_lines_are_rate_limited_and_nothing_else() {
        use log::Log;
        #[derive(Clone, Default)]
        struct Buf(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);
        impl std::io::Write for Buf {
            fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
                self.0.lock().unwrap().extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let buf = Buf::default();
        let inner = env_logger::Builder::new()
            .filter_level(log::LevelFilter::Info)
            .target(env_logger::Target::Pipe(Box::new(buf.clone())))
            .build();
        let logger = SecurityNoise::new(inner);
        let emit = |target: &str, msg: &str| {
            logger.log(
                &log::Record::builder().level(log::Level::Error).target(target).args(format_args!("{msg}")).build(),
            )
        };
        emit("rustdds::dds::pubsub", "Cannot add DataReader. Error: sending on a full channel");
        emit("rustdds::dds::pubsub", "Cannot remove Reader GUID 1");
        let out = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        assert_eq!(out.lines().count(), 2, "{out}");
        // The security start-up lines: the first goes out, the next ones within the period do not.
        for _ in 0..50 {
            emit(
                "rustdds::rtps::dp_event_loop",
                "Local reader GUID {x} and remote writer GUID {x} have incompatible security, ignoring the remote.",
            );
            emit("rustdds::security::security_plugins", "Could not find a remote EndpointCryptoHandle for the pair");
        }
        emit("rustdds::rtps::writer", "Failed to send message to readers. Encoding failed: something else");
        let out = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        assert_eq!(out.lines().count(), 4, "{out}");
        assert!(
            out.contains("incompatible security") && out.contains("at most one per 10 s; 0 similar dropped"),
            "{out}"
        );
        assert!(out.contains("something else"), "{out}");
    }

    #[test]
    fn domain_ids() {
        assert_eq!(parse_domain_id(None).unwrap(), 0);
        assert_eq!(parse_domain_id(Some("")).unwrap(), 0);
        assert_eq!(parse_domain_id(Some(" 42 ")).unwrap(), 42);
        assert_eq!(parse_domain_id(Some("232")).unwrap(), 232);
        for bad in ["233", "-1", "abc", "1.5"] {
            let e = parse_domain_id(Some(bad)).unwrap_err().to_string();
            assert!(e.contains("ROS_DOMAIN_ID"), "{e}");
        }
    }
}
