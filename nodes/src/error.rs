//! The nodes' error type.

/// Anything that stops a node.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// Bad command-line / ROS arguments or environment (exit code 2 in the binaries).
    #[error("{0}")]
    Usage(String),
    /// The scenario selection does not work with the config (exit code 2).
    #[error("{0}")]
    Plan(String),
    /// Creating a ROS entity failed.
    #[error("ROS 2: {0}")]
    Ros(String),
    /// The run could not proceed (missing peers, I/O).
    #[error("{0}")]
    Run(String),
}

impl NodeError {
    pub fn ros(e: impl std::fmt::Display) -> NodeError {
        NodeError::Ros(e.to_string())
    }
}
