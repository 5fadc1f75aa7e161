//! DDS Security at node start: the ROS 2 variables (`ROS_SECURITY_ENABLE`,
//! `ROS_SECURITY_KEYSTORE`, `ROS_SECURITY_STRATEGY`, `ROS_SECURITY_ENCLAVE_OVERRIDE`) and the
//! `--ros-args --enclave` option decide, as rcl does, whether a node's participant is secured and
//! with which enclave directory. The decision ([`decide`]) is pure; [`crate::ros::context_for`]
//! applies it.
//!
//! - `ROS_SECURITY_ENABLE` other than `true`: plain DDS (the other variables are ignored).
//! - `true`: the enclave (`ROS_SECURITY_ENCLAVE_OVERRIDE`, else `--enclave`, else `/`) must be a
//!   directory `KEYSTORE/enclaves/<enclave>` with the six files of
//!   [`crate::keystore::ENCLAVE_FILES`]. When it is not (or the binary was built without the
//!   `security` feature): `ROS_SECURITY_STRATEGY=Enforce` refuses to start, naming what is
//!   missing; any other strategy (Permissive, the default) starts on plain DDS with a warning.
//! - Credentials that are there but invalid (expired, signed by another CA, a permissions document
//!   that does not grant what the node creates) stop the node with RustDDS's reason, in either
//!   strategy (rcl does the same: Permissive only covers missing files).

use crate::error::NodeError;
use crate::keystore::{check_enclave_name, enclave_dir, ENCLAVE_FILES};
use std::path::PathBuf;

/// `ROS_SECURITY_STRATEGY`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Strategy {
    Enforce,
    Permissive,
}

/// The security variables of the environment.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SecurityEnv {
    pub enable: Option<String>,
    pub keystore: Option<String>,
    pub strategy: Option<String>,
    pub enclave_override: Option<String>,
}

impl SecurityEnv {
    pub fn from_env() -> SecurityEnv {
        let v = |k: &str| std::env::var(k).ok();
        SecurityEnv {
            enable: v("ROS_SECURITY_ENABLE"),
            keystore: v("ROS_SECURITY_KEYSTORE"),
            strategy: v("ROS_SECURITY_STRATEGY"),
            enclave_override: v("ROS_SECURITY_ENCLAVE_OVERRIDE"),
        }
    }

    pub fn strategy(&self) -> Strategy {
        match self.strategy.as_deref() {
            Some("Enforce") => Strategy::Enforce,
            _ => Strategy::Permissive,
        }
    }
}

/// What a node's participant uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Plain DDS; `Some(warning)` when security was asked for but is not possible (Permissive).
    Plain(Option<String>),
    /// Secured with the enclave's files in `dir`.
    Secured { enclave: String, dir: PathBuf },
}

/// Whether this build has DDS Security (the `security` feature).
pub const BUILT_WITH_SECURITY: bool = cfg!(feature = "security");

/// Decides as described in the module documentation; `exists(path)` tells whether a file or
/// directory is there (the file system, or a stand-in in tests).
pub fn decide(
    env: &SecurityEnv,
    enclave_arg: Option<&str>,
    built_with_security: bool,
    exists: impl Fn(&std::path::Path) -> bool,
) -> Result<Decision, NodeError> {
    if env.enable.as_deref() != Some("true") {
        return Ok(Decision::Plain(None));
    }
    let enclave = env.enclave_override.as_deref().filter(|s| !s.is_empty()).or(enclave_arg).unwrap_or("/").to_owned();
    check_enclave_name(&enclave).map_err(|e| NodeError::Usage(e.to_string()))?;
    let problem = if !built_with_security {
        Some("this binary was built without DDS Security (build with `--features security`)".to_owned())
    } else {
        match env.keystore.as_deref().filter(|s| !s.is_empty()) {
            None => Some("ROS_SECURITY_KEYSTORE is not set".to_owned()),
            Some(ks) => {
                let dir = enclave_dir(std::path::Path::new(ks), &enclave);
                let missing: Vec<&str> = ENCLAVE_FILES.iter().copied().filter(|f| !exists(&dir.join(f))).collect();
                if !exists(&dir) {
                    Some(format!("enclave {enclave}: no directory {}", dir.display()))
                } else if !missing.is_empty() {
                    Some(format!("enclave {enclave}: {} lacks {}", dir.display(), missing.join(", ")))
                } else {
                    return Ok(Decision::Secured { enclave, dir });
                }
            }
        }
    };
    let problem = problem.unwrap_or_default();
    match env.strategy() {
        Strategy::Enforce => Err(NodeError::Usage(format!(
            "DDS Security: ROS_SECURITY_ENABLE=true and ROS_SECURITY_STRATEGY=Enforce, but {problem}"
        ))),
        Strategy::Permissive => Ok(Decision::Plain(Some(format!(
            "DDS Security: ROS_SECURITY_ENABLE=true but {problem}; starting UNSECURED (ROS_SECURITY_STRATEGY is not \
             Enforce)"
        )))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn env(enable: &str, ks: Option<&str>, strategy: Option<&str>) -> SecurityEnv {
        SecurityEnv {
            enable: Some(enable.into()),
            keystore: ks.map(Into::into),
            strategy: strategy.map(Into::into),
            enclave_override: None,
        }
    }

    #[test]
    fn security_is_off_unless_enable_is_exactly_true() {
        for v in ["", "1", "TRUE", "True", "yes"] {
            assert_eq!(
                decide(&env(v, Some("/k"), Some("Enforce")), None, true, |_| true).unwrap(),
                Decision::Plain(None)
            );
        }
        assert_eq!(decide(&SecurityEnv::default(), None, true, |_| true).unwrap(), Decision::Plain(None));
    }

    #[test]
    fn the_enclave_directory_comes_from_the_keystore_and_the_enclave_option() {
        let d = decide(&env("true", Some("/k"), None), Some("/robot_1/coverage_controller"), true, |_| true).unwrap();
        assert_eq!(
            d,
            Decision::Secured {
                enclave: "/robot_1/coverage_controller".into(),
                dir: "/k/enclaves/robot_1/coverage_controller".into()
            }
        );
        let mut e = env("true", Some("/k"), None);
        e.enclave_override = Some("/operator".into());
        let d = decide(&e, Some("/robot_1/coverage_controller"), true, |_| true).unwrap();
        assert!(matches!(d, Decision::Secured { enclave, .. } if enclave == "/operator"));
        let d = decide(&env("true", Some("/k"), None), None, true, |_| true).unwrap();
        assert_eq!(d, Decision::Secured { enclave: "/".into(), dir: "/k/enclaves".into() });
    }

    #[test]
    fn missing_credentials_are_refused_under_enforce_and_warned_about_under_permissive() {
        let no_perm = |p: &Path| !p.ends_with("permissions.p7s");
        let e = decide(&env("true", Some("/k"), Some("Enforce")), Some("/swarm_sim"), true, no_perm).unwrap_err();
        let m = e.to_string();
        assert!(matches!(e, NodeError::Usage(_)));
        assert!(m.contains("Enforce") && m.contains("/k/enclaves/swarm_sim") && m.contains("permissions.p7s"), "{m}");
        let d = decide(&env("true", Some("/k"), Some("Permissive")), Some("/swarm_sim"), true, no_perm).unwrap();
        assert!(
            matches!(&d, Decision::Plain(Some(w)) if w.contains("UNSECURED") && w.contains("permissions.p7s")),
            "{d:?}"
        );
        let m = decide(&env("true", None, Some("Enforce")), None, true, |_| true).unwrap_err().to_string();
        assert!(m.contains("ROS_SECURITY_KEYSTORE is not set"), "{m}");
        let m = decide(&env("true", Some("/k"), Some("Enforce")), Some("/x"), true, |_| false).unwrap_err().to_string();
        assert!(m.contains("no directory /k/enclaves/x"), "{m}");
        let m = decide(&env("true", Some("/k"), Some("Enforce")), None, false, |_| true).unwrap_err().to_string();
        assert!(m.contains("built without DDS Security"), "{m}");
        let d = decide(&env("true", Some("/k"), None), None, false, |_| true).unwrap();
        assert!(matches!(d, Decision::Plain(Some(_))));
    }

    #[test]
    fn a_bad_enclave_name_is_a_usage_error() {
        let mut e = env("true", Some("/k"), None);
        e.enclave_override = Some("relative".into());
        assert!(matches!(decide(&e, None, true, |_| true), Err(NodeError::Usage(m)) if m.contains("relative")));
    }
}
