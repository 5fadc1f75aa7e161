//! An SROS2-style keystore for the swarm: the layout `ros2 security create_keystore` /
//! `create_enclave` make (one CA for identities and permissions, one enclave per node), the
//! governance document, and least-privilege permissions derived from the topic graph
//! ([`crate::topics::TOPICS`]). The documents are pure functions ([`governance_xml`],
//! [`permissions_xml`], [`grants`]); [`Keystore`] writes and signs them with the `openssl` command.
//!
//! Layout (as SROS2's, so `ROS_SECURITY_KEYSTORE` points at the same kind of directory):
//!
//! ```text
//! KEYSTORE/public/ca.cert.pem        (identity_ca.cert.pem, permissions_ca.cert.pem: copies)
//! KEYSTORE/private/ca.key.pem        (the CA's key; keep it off the robots)
//! KEYSTORE/enclaves/governance.xml, governance.p7s
//! KEYSTORE/enclaves/<enclave>/{cert.pem, key.pem, identity_ca.cert.pem, permissions_ca.cert.pem,
//!                              governance.p7s, permissions.xml, permissions.p7s}
//! ```

use crate::topics::{self, TopicSpec};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The enclave of the operator: reads every topic and may call every parameter service.
pub const OPERATOR: &str = "/operator";

/// The parameter services every node serves (`rcl_interfaces`).
pub const PARAM_SERVICES: [&str; 6] = [
    "describe_parameters",
    "get_parameter_types",
    "get_parameters",
    "list_parameters",
    "set_parameters",
    "set_parameters_atomically",
];

/// Who an enclave is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Role {
    Allocator,
    /// Region J (1-based).
    DensityServer(usize),
    /// Robot N (1-based).
    Controller(usize),
    Sim,
    Viz,
    /// Reads everything, sets parameters, publishes targets maps (`/swarm/targets`) and nothing
    /// of the control loop.
    Operator,
}

impl Role {
    /// The enclave name: the node's default fully qualified name (`/robot_1/coverage_controller`).
    pub fn enclave(&self) -> String {
        match self {
            Role::Allocator => "/task_allocator".into(),
            Role::DensityServer(j) => format!("/region_{j}/density_server"),
            Role::Controller(n) => format!("/robot_{n}/coverage_controller"),
            Role::Sim => "/swarm_sim".into(),
            Role::Viz => "/swarm_viz".into(),
            Role::Operator => OPERATOR.into(),
        }
    }

    /// The node kind as the topic table names publishers and subscribers.
    fn kind(&self) -> &'static str {
        match self {
            Role::Allocator => "task_allocator",
            Role::DensityServer(_) => "density_server",
            Role::Controller(_) => "coverage_controller",
            Role::Sim => "swarm_sim",
            Role::Viz => "swarm_viz",
            Role::Operator => "operator",
        }
    }

    /// The role of an enclave name made by [`Role::enclave`].
    pub fn from_enclave(name: &str) -> Option<Role> {
        let num = |s: &str| s.parse::<usize>().ok().filter(|&v| v >= 1);
        match name {
            "/task_allocator" => Some(Role::Allocator),
            "/swarm_sim" => Some(Role::Sim),
            "/swarm_viz" => Some(Role::Viz),
            OPERATOR => Some(Role::Operator),
            _ => {
                if let Some(j) = name.strip_prefix("/region_").and_then(|r| r.strip_suffix("/density_server")) {
                    num(j).map(Role::DensityServer)
                } else if let Some(n) =
                    name.strip_prefix("/robot_").and_then(|r| r.strip_suffix("/coverage_controller"))
                {
                    num(n).map(Role::Controller)
                } else {
                    None
                }
            }
        }
    }

    /// Every enclave of a swarm of `robots` robots and `regions` regions, plus the operator.
    pub fn all(robots: usize, regions: usize) -> Vec<Role> {
        let mut v = vec![Role::Allocator, Role::Sim, Role::Viz, Role::Operator];
        v.extend((1..=regions).map(Role::DensityServer));
        v.extend((1..=robots).map(Role::Controller));
        v
    }
}

/// The DDS topic names an enclave may publish and subscribe (`rt/…` topics, `rq/…Request` and
/// `rr/…Reply` service topics, ros2-client's `ros_discovery_info`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Grants {
    pub publish: Vec<String>,
    pub subscribe: Vec<String>,
}

/// Expands a table name with `N` / `J` for `role`: a controller gets only its own robot's
/// topics, a density server only its own region's; any other role every robot's / region's.
fn expand(spec: &TopicSpec, role: &Role, robots: usize, regions: usize) -> Vec<String> {
    expand_name(spec.name, role, robots, regions).into_iter().map(|n| format!("rt{n}")).collect()
}

/// [`expand`] of a bare ROS name (no DDS prefix).
fn expand_name(name: &str, role: &Role, robots: usize, regions: usize) -> Vec<String> {
    if name.contains("robot_N") {
        let ids: Vec<usize> = match role {
            Role::Controller(n) => vec![*n],
            _ => (1..=robots).collect(),
        };
        ids.into_iter().map(|i| name.replace("robot_N", &format!("robot_{i}"))).collect()
    } else if name.contains("region_J") {
        let ids: Vec<usize> = match role {
            Role::DensityServer(j) => vec![*j],
            _ => (1..=regions).collect(),
        };
        ids.into_iter().map(|i| name.replace("region_J", &format!("region_{i}"))).collect()
    } else {
        vec![name.to_owned()]
    }
}

/// The node kinds a table field names: `swarm_sim or crazyflie_bridge`, `a, b`, the first word of
/// each (`swarm_sim (with …)`).
fn names(field: &str) -> impl Iterator<Item = &str> {
    field.split(',').flat_map(|s| s.split(" or ")).filter_map(|s| s.split_whitespace().next())
}

/// Least privilege from the topic graph: a node publishes what the table says it publishes and
/// subscribes what it reads, with `N`/`J` narrowed to its own robot/region where it has one; it
/// serves only its own parameter services; every node may use ros2-client's infrastructure topics
/// (`ros_discovery_info`, `rt/rosout`, `rt/parameter_events`) and read `/clock` (ros2-client's
/// spinner subscribes it in every node). The server of a service of [`topics::SERVICES`] (the
/// operator's commands) may read its requests and write its replies. The operator reads every
/// `rt/` topic and is the only enclave that may send service requests: parameter requests and
/// the operator's commands.
pub fn grants(role: &Role, robots: usize, regions: usize) -> Grants {
    let mut g = Grants {
        publish: vec!["ros_discovery_info".into(), "rt/rosout".into(), "rt/parameter_events".into()],
        subscribe: vec!["ros_discovery_info".into(), "rt/parameter_events".into(), "rt/clock".into()],
    };
    if *role == Role::Operator {
        g.subscribe.push("rt/*".into());
        g.publish.push("rq/*Request".into());
        g.subscribe.push("rr/*Reply".into());
        return g;
    }
    for spec in topics::TOPICS {
        if names(spec.publisher).any(|p| p == role.kind()) {
            g.publish.extend(expand(spec, role, robots, regions));
        }
        if names(spec.subscribers).any(|s| s == role.kind()) {
            g.subscribe.extend(expand(spec, role, robots, regions));
        }
    }
    for spec in topics::SERVICES {
        if names(spec.server).any(|s| s == role.kind()) {
            for name in expand_name(spec.name, role, robots, regions) {
                g.subscribe.push(format!("rq{name}Request"));
                g.publish.push(format!("rr{name}Reply"));
            }
        }
    }
    let fqn = role.enclave();
    for s in PARAM_SERVICES {
        g.subscribe.push(format!("rq{fqn}/{s}Request"));
        g.publish.push(format!("rr{fqn}/{s}Reply"));
    }
    g.publish.dedup();
    g.subscribe.dedup();
    g
}

/// The domains the documents cover (`ROS_DOMAIN_ID`'s range).
pub const DOMAINS: (u16, u16) = (0, 232);

/// The governance document: no unauthenticated participants, join access control, discovery and
/// liveliness encrypted, every topic with read and write access control and its data and
/// submessages encrypted (SROS2's default, with RTPS-message protection off: RustDDS does not
/// protect whole RTPS messages on send).
pub fn governance_xml() -> String {
    let (lo, hi) = DOMAINS;
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id_range>
          <min>{lo}</min>
          <max>{hi}</max>
        </id_range>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"#
    )
}

/// A validity interval in the permissions' XML format (`CCYY-MM-DDThh:mm:ss`, UTC).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Validity {
    pub not_before: String,
    pub not_after: String,
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The permissions document of `enclave`: one grant for subject `CN=<enclave>`, allowing
/// `grants` on [`DOMAINS`], default DENY.
pub fn permissions_xml(enclave: &str, grants: &Grants, validity: &Validity) -> String {
    let (lo, hi) = DOMAINS;
    let list = |v: &[String]| {
        let mut s = String::new();
        for t in v {
            let _ = writeln!(s, "            <topic>{}</topic>", xml_escape(t));
        }
        s
    };
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{name}">
      <subject_name>CN={name}</subject_name>
      <validity>
        <not_before>{nb}</not_before>
        <not_after>{na}</not_after>
      </validity>
      <allow_rule>
        <domains>
          <id_range>
            <min>{lo}</min>
            <max>{hi}</max>
          </id_range>
        </domains>
        <publish>
          <topics>
{publish}          </topics>
        </publish>
        <subscribe>
          <topics>
{subscribe}          </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"#,
        name = xml_escape(enclave),
        nb = validity.not_before,
        na = validity.not_after,
        publish = list(&grants.publish),
        subscribe = list(&grants.subscribe),
    )
}

/// An enclave name that is not absolute with non-empty segments of `[A-Za-z0-9_]`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EnclaveNameError {
    #[error("enclave '{name}': must start with '/'")]
    NotAbsolute { name: String },
    #[error("enclave '{name}': segments must be non-empty and of [A-Za-z0-9_]")]
    BadSegment { name: String },
}

/// Making a keystore or an enclave in it failed.
#[derive(Debug, thiserror::Error)]
pub enum KeystoreError {
    #[error(transparent)]
    EnclaveName(#[from] EnclaveNameError),
    #[error("{}: a keystore is already there (private/ca.key.pem exists)", root.display())]
    AlreadyThere { root: PathBuf },
    #[error("{}: no keystore there (private/ca.key.pem missing)", root.display())]
    NoKeystore { root: PathBuf },
    #[error("robots and regions must both be at least 1")]
    EmptySwarm,
    /// `what` is the step (`CA key`, `signing`, ...).
    #[error("{what}: cannot run openssl ({error}); install it (apt-get install openssl)")]
    NoOpenssl { what: &'static str, error: std::io::Error },
    #[error("{what}: openssl {command} failed: {stderr}")]
    Openssl { what: &'static str, command: String, stderr: String },
    #[error("writing {}: {error}", path.display())]
    Write { path: PathBuf, error: std::io::Error },
    #[error("creating {}: {error}", path.display())]
    CreateDir { path: PathBuf, error: std::io::Error },
    #[error("copying {} to {}: {error}", from.display(), to.display())]
    Copy { from: PathBuf, to: PathBuf, error: std::io::Error },
}

/// Checks an enclave name: absolute, segments of `[A-Za-z0-9_]`, no empty segment.
pub fn check_enclave_name(name: &str) -> Result<(), EnclaveNameError> {
    let Some(rest) = name.strip_prefix('/') else {
        return Err(EnclaveNameError::NotAbsolute { name: name.into() });
    };
    if rest.is_empty() {
        return Ok(());
    }
    for seg in rest.split('/') {
        if seg.is_empty() || !seg.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(EnclaveNameError::BadSegment { name: name.into() });
        }
    }
    Ok(())
}

/// The directory of `enclave` in the keystore `keystore` (`KEYSTORE/enclaves/<enclave>`).
pub fn enclave_dir(keystore: &Path, enclave: &str) -> PathBuf {
    let mut p = keystore.join("enclaves");
    for seg in enclave.split('/').filter(|s| !s.is_empty()) {
        p.push(seg);
    }
    p
}

/// The files a node needs in its enclave directory (ros2's default names).
pub const ENCLAVE_FILES: [&str; 6] =
    ["identity_ca.cert.pem", "cert.pem", "key.pem", "permissions_ca.cert.pem", "governance.p7s", "permissions.p7s"];

/// The validity of certificates and permissions: `start_days` from now (negative: in the past),
/// for `days` days.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Period {
    pub start_days: i64,
    pub days: i64,
}

impl Default for Period {
    fn default() -> Self {
        Period { start_days: 0, days: 3650 }
    }
}

/// A keystore on disk, made with the `openssl` command.
pub struct Keystore {
    pub root: PathBuf,
}

fn openssl(args: &[&str], what: &'static str) -> Result<(), KeystoreError> {
    let out = Command::new("openssl").args(args).output().map_err(|error| KeystoreError::NoOpenssl { what, error })?;
    if out.status.success() {
        Ok(())
    } else {
        Err(KeystoreError::Openssl {
            what,
            command: args.first().copied().unwrap_or_default().to_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_owned(),
        })
    }
}

fn write(path: &Path, text: &str) -> Result<(), KeystoreError> {
    std::fs::write(path, text).map_err(|error| KeystoreError::Write { path: path.into(), error })
}

fn mkdir(path: &Path) -> Result<(), KeystoreError> {
    std::fs::create_dir_all(path).map_err(|error| KeystoreError::CreateDir { path: path.into(), error })
}

fn copy(from: &Path, to: &Path) -> Result<(), KeystoreError> {
    std::fs::copy(from, to).map(|_| ()).map_err(|error| KeystoreError::Copy { from: from.into(), to: to.into(), error })
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap_or("")
}

/// `openssl ca`'s date format (`YYYYMMDDHHMMSSZ`) and the permissions' XML format, `days` from
/// now (UTC), from the system clock.
fn dates(days: i64) -> (String, String) {
    let now =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() as i64).unwrap_or(0);
    let t = now + days * 86_400;
    let (days_since, secs) = (t.div_euclid(86_400), t.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days_since + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    let (hh, mm, ss) = (secs / 3600, secs % 3600 / 60, secs % 60);
    (format!("{y:04}{m:02}{d:02}{hh:02}{mm:02}{ss:02}Z"), format!("{y:04}-{m:02}-{d:02}T{hh:02}:{mm:02}:{ss:02}"))
}

impl Keystore {
    pub fn new(root: impl Into<PathBuf>) -> Keystore {
        Keystore { root: root.into() }
    }

    fn ca_key(&self) -> PathBuf {
        self.root.join("private/ca.key.pem")
    }
    fn ca_cert(&self) -> PathBuf {
        self.root.join("public/ca.cert.pem")
    }

    /// Creates the CA (an ECDSA P-256 key and a self-signed certificate valid `period`) and the
    /// signed governance document. Refuses to overwrite an existing CA.
    pub fn create(&self, period: Period) -> Result<(), KeystoreError> {
        if self.ca_key().exists() {
            return Err(KeystoreError::AlreadyThere { root: self.root.clone() });
        }
        for d in ["private", "public", "enclaves"] {
            mkdir(&self.root.join(d))?;
        }
        let (key, cert) = (self.ca_key(), self.ca_cert());
        openssl(&["genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256", "-out", s(&key)], "CA key")?;
        let cfg = self.ca_config()?;
        let csr = self.root.join("private/ca.csr.pem");
        openssl(&["req", "-new", "-key", s(&key), "-subj", "/CN=coverage_swarm CA", "-out", s(&csr)], "CA request")?;
        let (start, _) = dates(period.start_days);
        let (end, _) = dates(period.start_days + period.days);
        openssl(
            &[
                "ca",
                "-batch",
                "-selfsign",
                "-config",
                s(&cfg),
                "-extensions",
                "v3_ca",
                "-keyfile",
                s(&key),
                "-in",
                s(&csr),
                "-out",
                s(&cert),
                "-notext",
                "-startdate",
                &start,
                "-enddate",
                &end,
            ],
            "CA certificate",
        )?;
        for name in ["identity_ca", "permissions_ca"] {
            copy(&cert, &self.root.join(format!("public/{name}.cert.pem")))?;
            copy(&key, &self.root.join(format!("private/{name}.key.pem")))?;
        }
        let gov = self.root.join("enclaves/governance.xml");
        write(&gov, &governance_xml())?;
        self.sign(&gov, &self.root.join("enclaves/governance.p7s"))
    }

    /// `openssl ca`'s configuration and database under `private/`.
    fn ca_config(&self) -> Result<PathBuf, KeystoreError> {
        let dir = self.root.join("private/ca");
        mkdir(&dir.join("newcerts"))?;
        let index = dir.join("index.txt");
        if !index.exists() {
            write(&index, "")?;
            write(&dir.join("serial"), "1000\n")?;
        }
        let cfg = dir.join("openssl.cnf");
        write(
            &cfg,
            &format!(
                "[ca]\ndefault_ca = swarm\n[swarm]\ndir = {d}\ndatabase = $dir/index.txt\nnew_certs_dir = $dir/newcerts\n\
                 serial = $dir/serial\ndefault_md = sha256\npolicy = any\nunique_subject = no\nemail_in_dn = no\n\
                 copy_extensions = none\n[any]\ncommonName = supplied\n[v3_ca]\nbasicConstraints = critical,CA:true\n\
                 keyUsage = critical,keyCertSign,cRLSign\nsubjectKeyIdentifier = hash\n[v3_enclave]\n\
                 basicConstraints = critical,CA:false\nkeyUsage = critical,digitalSignature,keyAgreement\n",
                d = s(&dir)
            ),
        )?;
        Ok(cfg)
    }

    /// Signs `doc` with the CA (S/MIME, as the DDS Security spec and SROS2 want) into `out`.
    pub fn sign(&self, doc: &Path, out: &Path) -> Result<(), KeystoreError> {
        self.sign_with(doc, out, &self.ca_cert(), &self.ca_key())
    }

    /// Signs `doc` with another certificate and key (for tests of wrongly signed documents).
    pub fn sign_with(&self, doc: &Path, out: &Path, cert: &Path, key: &Path) -> Result<(), KeystoreError> {
        openssl(
            &[
                "smime",
                "-sign",
                "-text",
                "-md",
                "sha256",
                "-in",
                s(doc),
                "-out",
                s(out),
                "-signer",
                s(cert),
                "-inkey",
                s(key),
            ],
            "signing",
        )
    }

    /// Creates the enclave `name` with permissions `grants`: its key, a certificate with subject
    /// `CN=<name>` signed by the CA (valid `cert_period`), the CA certificates, the governance,
    /// and its permissions (valid `permissions_period`), signed.
    pub fn create_enclave(
        &self,
        name: &str,
        grants: &Grants,
        cert_period: Period,
        permissions_period: Period,
    ) -> Result<PathBuf, KeystoreError> {
        check_enclave_name(name)?;
        if !self.ca_key().exists() {
            return Err(KeystoreError::NoKeystore { root: self.root.clone() });
        }
        let dir = enclave_dir(&self.root, name);
        mkdir(&dir)?;
        let key = dir.join("key.pem");
        openssl(
            &["genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256", "-out", s(&key)],
            "enclave key",
        )?;
        let csr = dir.join("cert.csr.pem");
        openssl(
            &["req", "-new", "-key", s(&key), "-subj", &format!("/CN={}", name.replace('/', "\\/")), "-out", s(&csr)],
            "enclave request",
        )?;
        let cfg = self.ca_config()?;
        let (start, _) = dates(cert_period.start_days);
        let (end, _) = dates(cert_period.start_days + cert_period.days);
        openssl(
            &[
                "ca",
                "-batch",
                "-config",
                s(&cfg),
                "-extensions",
                "v3_enclave",
                "-cert",
                s(&self.ca_cert()),
                "-keyfile",
                s(&self.ca_key()),
                "-in",
                s(&csr),
                "-out",
                s(&dir.join("cert.pem")),
                "-notext",
                "-startdate",
                &start,
                "-enddate",
                &end,
            ],
            "enclave certificate",
        )?;
        let _ = std::fs::remove_file(&csr);
        copy(&self.ca_cert(), &dir.join("identity_ca.cert.pem"))?;
        copy(&self.ca_cert(), &dir.join("permissions_ca.cert.pem"))?;
        copy(&self.root.join("enclaves/governance.p7s"), &dir.join("governance.p7s"))?;
        let (_, nb) = dates(permissions_period.start_days);
        let (_, na) = dates(permissions_period.start_days + permissions_period.days);
        let perm = dir.join("permissions.xml");
        write(&perm, &permissions_xml(name, grants, &Validity { not_before: nb, not_after: na }))?;
        self.sign(&perm, &dir.join("permissions.p7s"))?;
        Ok(dir)
    }

    /// Creates the keystore and every enclave of a swarm of `robots` robots and `regions`
    /// regions (and the operator), each with [`grants`].
    pub fn create_swarm(&self, robots: usize, regions: usize, period: Period) -> Result<Vec<String>, KeystoreError> {
        if robots == 0 || regions == 0 {
            return Err(KeystoreError::EmptySwarm);
        }
        if !self.ca_key().exists() {
            self.create(period)?;
        }
        let mut names = Vec::new();
        for role in Role::all(robots, regions) {
            let name = role.enclave();
            self.create_enclave(&name, &grants(&role, robots, regions), period, period)?;
            names.push(name);
        }
        Ok(names)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_controller_publishes_only_its_own_command_and_no_parameter_requests() {
        let g = grants(&Role::Controller(2), 6, 3);
        assert!(g.publish.contains(&"rt/robot_2/cmd_vel".to_owned()));
        assert!(g.publish.contains(&"rt/robot_2/controller_status".to_owned()));
        assert!(!g.publish.iter().any(|t| t.contains("robot_1") || t.contains("robot_3")), "{:?}", g.publish);
        assert!(!g.publish.iter().any(|t| t.starts_with("rq/")), "{:?}", g.publish);
        assert!(g.subscribe.contains(&"rt/robot_2/density_patch".to_owned()));
        assert!(!g.subscribe.iter().any(|t| t.contains("robot_1/")), "{:?}", g.subscribe);
        assert!(g.subscribe.contains(&"rq/robot_2/coverage_controller/set_parametersRequest".to_owned()));
        assert!(g.publish.contains(&"rr/robot_2/coverage_controller/set_parametersReply".to_owned()));
        assert!(!g.publish.contains(&"rt/swarm/poses".to_owned()));
    }

    #[test]
    fn only_the_sim_publishes_poses_and_clock_and_only_the_allocator_assignments() {
        let roles = Role::all(4, 2);
        for role in &roles {
            let g = grants(role, 4, 2);
            let has = |t: &str| g.publish.iter().any(|p| p == t);
            assert_eq!(has("rt/swarm/poses"), *role == Role::Sim, "{role:?}");
            assert_eq!(has("rt/clock"), *role == Role::Sim, "{role:?}");
            assert_eq!(has("rt/robot_3/pose"), *role == Role::Sim, "{role:?}");
            assert_eq!(has("rt/swarm/region_assignments"), *role == Role::Allocator, "{role:?}");
            assert_eq!(g.publish.iter().any(|p| p.starts_with("rq/")), *role == Role::Operator, "{role:?}");
            assert!(!has("rt/*"), "{role:?}");
        }
        let sim = grants(&Role::Sim, 4, 2);
        for n in 1..=4 {
            assert!(sim.subscribe.contains(&format!("rt/robot_{n}/cmd_vel")));
        }
        // The battery states (adaptive.battery): from swarm_sim to each robot's controller.
        assert!(sim.publish.contains(&"rt/robot_3/battery_state".to_owned()), "{:?}", sim.publish);
        let c = grants(&Role::Controller(3), 4, 2);
        assert!(c.subscribe.contains(&"rt/robot_3/battery_state".to_owned()), "{:?}", c.subscribe);
        let ds = grants(&Role::DensityServer(2), 4, 2);
        assert!(ds.publish.contains(&"rt/region_2/status".to_owned()));
        assert!(!ds.publish.contains(&"rt/region_1/status".to_owned()));
    }

    /// DDS Security's topic expressions (fnmatch): `*` matches any run of characters.
    fn glob(pattern: &str, name: &str) -> bool {
        match pattern.split_once('*') {
            None => pattern == name,
            Some((head, tail)) => {
                name.starts_with(head) && (0..=name.len() - head.len()).any(|i| glob(tail, &name[head.len() + i..]))
            }
        }
    }

    #[test]
    fn only_the_operator_may_call_the_operator_services_and_only_the_sim_serves_them() {
        assert!(glob("rq/*Request", "rq/swarm/landRequest") && !glob("rt/*", "rq/swarm/landRequest"));
        let services = [
            "/swarm/emergency_stop".to_owned(),
            "/swarm/land".to_owned(),
            "/swarm/pause".to_owned(),
            crate::operator::go_home(3),
        ];
        for role in Role::all(4, 2) {
            let g = grants(&role, 4, 2);
            let publishes = |t: &str| g.publish.iter().any(|p| glob(p, t));
            let subscribes = |t: &str| g.subscribe.iter().any(|p| glob(p, t));
            for s in &services {
                let (rq, rr) = (format!("rq{s}Request"), format!("rr{s}Reply"));
                assert_eq!(publishes(&rq), role == Role::Operator, "{role:?} publishes {rq}");
                assert_eq!(subscribes(&rr), role == Role::Operator, "{role:?} subscribes {rr}");
                assert_eq!(subscribes(&rq), role == Role::Sim, "{role:?} subscribes {rq}");
                assert_eq!(publishes(&rr), role == Role::Sim, "{role:?} publishes {rr}");
            }
            assert_eq!(publishes("rt/swarm/operator_state"), role == Role::Sim, "{role:?}");
        }
        let sim = grants(&Role::Sim, 4, 2);
        assert!(sim.subscribe.contains(&"rq/robot_4/go_homeRequest".to_owned()), "every robot's go_home");
        let x = permissions_xml(
            "/swarm_sim",
            &sim,
            &Validity { not_before: "2026-01-01T00:00:00".into(), not_after: "2036-01-01T00:00:00".into() },
        );
        assert!(x.contains("<topic>rq/swarm/emergency_stopRequest</topic>"), "{x}");
        assert!(x.contains("<topic>rr/swarm/emergency_stopReply</topic>"), "{x}");
    }

    #[test]
    fn enclave_names_round_trip_and_bad_ones_are_refused() {
        for role in Role::all(3, 2) {
            assert_eq!(Role::from_enclave(&role.enclave()), Some(role.clone()));
            assert!(check_enclave_name(&role.enclave()).is_ok());
        }
        assert_eq!(Role::from_enclave("/robot_0/coverage_controller"), None);
        assert!(check_enclave_name("robot_1").is_err());
        assert!(check_enclave_name("/robot_1//x").is_err());
        assert!(check_enclave_name("/robot 1").is_err());
        assert_eq!(
            enclave_dir(Path::new("/k"), "/robot_1/coverage_controller"),
            Path::new("/k/enclaves/robot_1/coverage_controller")
        );
    }

    #[test]
    fn dates_are_civil_utc() {
        // 1970-01-01 + 19723 days = 2024-01-01.
        let (a, b) = dates(0);
        assert_eq!(a.len(), 15);
        assert_eq!(&b[4..5], "-");
        let now_days =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs() as i64 / 86_400;
        let (_, x) = dates(19_723 - now_days);
        assert_eq!(&x[..10], "2024-01-01");
        let (_, y) = dates(-now_days);
        assert_eq!(&y[..10], "1970-01-01");
        let (_, z) = dates(11_016 - now_days); // 2000-02-29
        assert_eq!(&z[..10], "2000-02-29");
    }

    #[test]
    fn permissions_name_the_subject_and_deny_by_default() {
        let x = permissions_xml(
            "/swarm_sim",
            &grants(&Role::Sim, 2, 1),
            &Validity { not_before: "2026-01-01T00:00:00".into(), not_after: "2036-01-01T00:00:00".into() },
        );
        assert!(x.contains("<subject_name>CN=/swarm_sim</subject_name>"));
        assert!(x.contains("<default>DENY</default>"));
        assert!(x.contains("<topic>rt/swarm/poses</topic>"));
        assert!(governance_xml().contains("<allow_unauthenticated_participants>false"));
    }
}
