//! What the five binaries share: parse → load → log → Context → run under signals → ordered
//! shutdown → exit code (0 done, 1 runtime error, 2 bad arguments/config/environment).

use crate::cli::{domain_id_from_env, init_logging, parse_ros_args, split_ros_args};
use crate::error::NodeError;
use crate::security::{decide, Decision, SecurityEnv, BUILT_WITH_SECURITY};
use ros2_client::Context;
use std::future::Future;
use std::process::ExitCode;

/// Exit code of an error: 2 for usage / plan errors, 1 otherwise.
pub fn exit_code(e: &NodeError) -> ExitCode {
    match e {
        NodeError::Usage(_) | NodeError::Plan(_) => ExitCode::from(2),
        _ => ExitCode::from(1),
    }
}

/// The `ROS_DISTRO` to set at start when it is unset or empty: the distribution ros2-client was
/// built for (jazzy), so its start-up check has no "ROS_DISTRO is not set" to warn about. A value
/// that is set is kept; ros2-client compares it with the build and logs a mismatch.
pub fn default_ros_distro(current: Option<&std::ffi::OsStr>) -> Option<&'static str> {
    current.is_none_or(|v| v.is_empty()).then(|| ros2_client::COMPILED_ROS_DISTRO.as_str())
}

/// Sets [`default_ros_distro`]; called first in `main`, before any thread exists.
pub fn set_default_ros_distro() {
    if let Some(d) = default_ros_distro(std::env::var_os("ROS_DISTRO").as_deref()) {
        std::env::set_var("ROS_DISTRO", d);
    }
}

/// Sets the default `ROS_DISTRO`, initialises logging, reads ROS_DOMAIN_ID, prepares with `setup` (config, plan) and runs
/// `run(ctx, prepared, shutdown)` on a tokio runtime; the Context is dropped after the node.
pub fn main_with<P, F, Fut, T>(name: &str, setup: impl FnOnce() -> Result<P, NodeError>, run: F) -> ExitCode
where
    F: FnOnce(Context, P) -> Fut,
    Fut: Future<Output = (Context, Result<T, NodeError>)>,
{
    set_default_ros_distro();
    init_logging();
    let fail = |e: NodeError| {
        eprintln!("{name}: error: {e}");
        exit_code(&e)
    };
    let domain = match domain_id_from_env() {
        Ok(d) => d,
        Err(e) => return fail(e),
    };
    // `--ros-args --enclave` (the binaries' own parse already accepted the arguments).
    let (_, ros) = split_ros_args(std::env::args().collect());
    let enclave = parse_ros_args(&ros).ok().and_then(|r| r.enclave);
    let security = match decide(&SecurityEnv::from_env(), enclave.as_deref(), BUILT_WITH_SECURITY, |p| p.exists()) {
        Ok(d) => d,
        Err(e) => return fail(e),
    };
    let prepared = match setup() {
        Ok(p) => p,
        Err(e) => return fail(e),
    };
    // One thread for the node's loop and its spinner: RustDDS already runs its own event-loop
    // threads, and a multi-threaded runtime only added hand-offs between workers (measured on the
    // lockstep paper run: ~25 % fewer context switches per step, slightly less CPU).
    let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => return fail(NodeError::Run(format!("tokio runtime: {e}"))),
    };
    let res = rt.block_on(async move {
        let ctx = crate::ros::context_for(domain, &security)?;
        match &security {
            Decision::Secured { enclave, .. } => {
                log::info!("{name}: ROS_DOMAIN_ID {domain}, DDS Security, enclave {enclave}")
            }
            Decision::Plain(_) => log::info!("{name}: ROS_DOMAIN_ID {domain}"),
        }
        let (ctx, r) = run(ctx, prepared).await;
        drop(ctx);
        r
    });
    match res {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => fail(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::OsStr;

    #[test]
    fn ros_distro_defaults_to_the_build_only_when_unset() {
        assert_eq!(default_ros_distro(None), Some("jazzy"));
        assert_eq!(default_ros_distro(Some(OsStr::new(""))), Some("jazzy"));
        assert_eq!(default_ros_distro(Some(OsStr::new("jazzy"))), None);
        assert_eq!(default_ros_distro(Some(OsStr::new("humble"))), None, "a set value is kept");
    }
}
