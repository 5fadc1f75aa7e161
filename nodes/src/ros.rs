//! Small helpers over ros2-client: typed topics, node start/stop in the documented order, and
//! `/clock` time for `use_sim_time`.

use crate::error::NodeError;
use crate::params::{ParamTable, ParamUpdates};
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::RosMessage;
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription,
};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::future::Future;
use tokio::task::JoinHandle;

/// The largest sample a node receives: larger ones are dropped by the DDS layer at their first
/// fragments, before anything is allocated or decoded (docs/limits.md). Twice the largest
/// legitimate one: a region's density grid or assignment at the config's raster and grid limits.
pub const MAX_SAMPLE_BYTES: usize = 8 << 20;

/// A Context on DDS domain `domain` (`Context::new()` would always use 0); sets the process's
/// sample size limit ([`MAX_SAMPLE_BYTES`]); with the discovery settings of the environment
/// ([`crate::cli::discovery_from_env`]).
pub fn context(domain: u16) -> Result<Context, NodeError> {
    context_with(domain, &crate::cli::discovery_from_env()?)
}

/// Makes the endpoints of `ctx` that are created from now on announce their REP-2011 type hash
/// (`typehash=RIHS01_…;` in USER_DATA, as Jazzy's nodes do), for every type of
/// [`coverage_msgs::type_hash::definitions`] (the parameter services' request and response types
/// included); `ros2 topic info -v` then shows it.
pub fn advertise_type_hashes(ctx: &Context) {
    match coverage_msgs::type_hash::all_type_hashes() {
        Ok(hashes) => {
            let dp = ctx.domain_participant();
            for (name, hash) in hashes {
                // `pkg/msg/Type` → the DDS type `pkg::msg::dds_::Type_` (`srv` likewise).
                let mut parts = name.splitn(3, '/');
                if let (Some(pkg), Some(kind), Some(ty)) = (parts.next(), parts.next(), parts.next()) {
                    dp.set_endpoint_user_data(
                        &format!("{pkg}::{kind}::dds_::{ty}_"),
                        format!("typehash={hash};").as_bytes(),
                    );
                }
            }
        }
        Err(e) => log::warn!("type hashes not advertised: {e}"),
    }
}

/// A Context on DDS domain `domain` with the discovery settings `d`: static peers get SPDP by
/// unicast; `LOCALHOST` without static peers keeps every interface but loopback out of multicast
/// and of the advertised locators (with static peers those need the host's other interfaces, so
/// `LOCALHOST` then changes nothing, as said in a warning).
pub fn context_with(domain: u16, d: &crate::cli::Discovery) -> Result<Context, NodeError> {
    use crate::cli::DiscoveryRange;
    ros2_client::dds::rustdds::set_max_sample_size(MAX_SAMPLE_BYTES);
    if d.peers.is_empty() && d.range == DiscoveryRange::Subnet {
        let ctx = Context::with_options(ContextOptions::new().domain_id(domain)).map_err(NodeError::ros)?;
        advertise_type_hashes(&ctx);
        return Ok(ctx);
    }
    let mut b = ros2_client::dds::rustdds::DomainParticipantBuilder::new(domain);
    if !d.peers.is_empty() {
        log::info!("static discovery peers (ROS_STATIC_PEERS): {:?}", d.peers);
        b = b.static_peers(d.peers.clone());
        if d.range == DiscoveryRange::Localhost {
            log::warn!(
                "ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST with ROS_STATIC_PEERS: multicast stays on every interface \
                 (the static peers need this host's other interfaces); see docs/deploy.md"
            );
        }
    } else {
        b = b.with_only_networks([std::net::Ipv4Addr::LOCALHOST]);
    }
    let dp = b.build().map_err(NodeError::ros)?;
    let ctx = Context::from_domain_participant(dp).map_err(NodeError::ros)?;
    advertise_type_hashes(&ctx);
    Ok(ctx)
}

/// A Context on DDS domain `domain`, secured as `decision` says ([`crate::security::decide`]).
/// Invalid credentials (expired, wrongly signed, not granting what ros2-client creates) fail
/// with RustDDS's reason and the enclave's directory.
pub fn context_for(domain: u16, decision: &crate::security::Decision) -> Result<Context, NodeError> {
    use crate::security::Decision;
    match decision {
        Decision::Plain(warning) => {
            if let Some(w) = warning {
                log::warn!("{w}");
            }
            context(domain)
        }
        Decision::Secured { enclave, dir } => secure_context(domain, enclave, dir),
    }
}

/// A Context secured with the enclave files in `dir` (ros2's default names; the private key is
/// not password-protected).
#[cfg(feature = "security")]
pub fn secure_context(domain: u16, enclave: &str, dir: &std::path::Path) -> Result<Context, NodeError> {
    ros2_client::dds::rustdds::set_max_sample_size(MAX_SAMPLE_BYTES);
    let opts = ContextOptions::new().domain_id(domain).enable_security(dir, String::new());
    let ctx = Context::with_options(opts).map_err(|e| {
        NodeError::Ros(format!("DDS Security: enclave {enclave} ({}): credentials refused: {e}", dir.display()))
    })?;
    advertise_type_hashes(&ctx);
    Ok(ctx)
}

/// Without the `security` feature a secured Context cannot be made.
#[cfg(not(feature = "security"))]
pub fn secure_context(_domain: u16, enclave: &str, _dir: &std::path::Path) -> Result<Context, NodeError> {
    Err(NodeError::Usage(format!(
        "DDS Security: enclave {enclave}: this binary was built without DDS Security (build with `--features security`)"
    )))
}

/// A node with its spinner running on the current tokio runtime. Shutdown order: drop the
/// publishers and subscriptions → [`RosNode::shutdown`] (drop the node, await the spinner); the
/// Context is dropped last by its owner.
pub struct RosNode {
    pub node: Node,
    spin: Option<JoinHandle<()>>,
}

impl RosNode {
    /// A node without parameter services (test probes, helpers).
    pub fn new(ctx: &Context, namespace: &str, name: &str) -> Result<RosNode, NodeError> {
        Self::with_options(ctx, namespace, name, Self::base_options().start_parameter_services(false))
    }

    /// A node that serves `params` (`ros2 param ...`); accepted live changes arrive on the
    /// returned channel.
    pub fn with_params(
        ctx: &Context,
        namespace: &str,
        name: &str,
        params: &ParamTable,
    ) -> Result<(RosNode, ParamUpdates), NodeError> {
        let (opts, rx) = params.node_options(Self::base_options());
        Ok((Self::with_options(ctx, namespace, name, opts)?, rx))
    }

    fn base_options() -> NodeOptions {
        NodeOptions::new().enable_rosout(true)
    }

    fn with_options(ctx: &Context, namespace: &str, name: &str, opts: NodeOptions) -> Result<RosNode, NodeError> {
        let nn = NodeName::new(namespace, name)
            .map_err(|e| NodeError::Usage(format!("node name {namespace}/{name}: {e:?}")))?;
        let mut node = ctx.new_node(nn, opts).map_err(NodeError::ros)?;
        let spinner = node.spinner().map_err(NodeError::ros)?;
        let spin = tokio::spawn(async move {
            if let Err(e) = spinner.spin().await {
                log::error!("spinner stopped with an error: {e:?}");
            }
        });
        Ok(RosNode { node, spin: Some(spin) })
    }

    pub fn publisher<M: RosMessage + Serialize>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Publisher<M>, NodeError> {
        let t = self.topic::<M>(topic, qos)?;
        self.node.create_publisher::<M>(&t, Some(qos.clone())).map_err(NodeError::ros)
    }

    /// A subscription. (RustDDS hands new readers to its event loop through a bounded channel;
    /// the vendored copy waits for room there, up to 10 s, instead of failing the creation when a
    /// burst of new readers outruns a busy event loop: `vendor/rustdds/PATCHED.md`.)
    pub fn subscription<M: RosMessage + DeserializeOwned + 'static>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<Subscription<M>, NodeError> {
        let t = self.topic::<M>(topic, qos)?;
        self.node.create_subscription::<M>(&t, Some(qos.clone())).map_err(NodeError::ros)
    }

    fn topic<M: RosMessage>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::dds::rustdds::Topic, NodeError> {
        let name = Name::parse(topic).map_err(|e| NodeError::Usage(format!("topic {topic}: {e:?}")))?;
        self.node.create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), qos).map_err(NodeError::ros)
    }

    /// Drops the node (its `Drop` signals the spinner to stop) and waits for the spinner.
    /// Drop the publishers and subscriptions first.
    ///
    /// Measured with ros2-client 0.12.1: calling `Node::stop_spinner()` first makes the node's
    /// `Drop` log "Cannot notify spin task to stop: Closed" (the spinner already dropped its
    /// receiver); letting `Drop` send the only stop signal ends cleanly.
    pub async fn shutdown(mut self) {
        let spin = self.spin.take();
        drop(self.node);
        if let Some(h) = spin {
            let _ = h.await;
        }
    }
}

/// Turns a shutdown future into something `select!` can poll repeatedly.
pub fn fuse_shutdown<F: Future<Output = ()>>(f: F) -> std::pin::Pin<Box<futures::future::Fuse<F>>> {
    use futures::FutureExt;
    Box::pin(f.fuse())
}

/// Wall-clock time as a ROS stamp.
pub fn wall_now() -> Time {
    let d = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    Time::from_nanos(d.as_nanos().min(i64::MAX as u128) as i64)
}

/// "Now" for stamps that are not tied to a simulation step: the latest `/clock` sample when
/// `use_sim_time` is set (zero until one arrives), else wall time.
#[derive(Clone, Debug, Default)]
pub struct NodeClock {
    pub use_sim_time: bool,
    pub latest_clock: Option<Time>,
}

impl NodeClock {
    pub fn now(&self) -> Time {
        if self.use_sim_time {
            self.latest_clock.unwrap_or(Time::ZERO)
        } else {
            wall_now()
        }
    }
}

/// Publishes `m`, logging (not failing) when the writer refuses it.
pub fn publish<M: Serialize + std::fmt::Debug>(p: &Publisher<M>, m: M, what: &str) {
    if let Err(e) = p.publish(m) {
        log::warn!("publishing {what} failed: {e:?}");
    }
}
