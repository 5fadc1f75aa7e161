//! coverage-nodes: the ROS 2 node system of coverage-swarm over ros2-client / RustDDS.
//!
//! Five nodes wrap coverage-core and add nothing algorithmic ([`topics`] is the topic graph):
//! - [`allocator::run_task_allocator`]: layer 1, once; latched region assignments that carry it
//!   ([`assignment`]) to every other node, so only the allocator reads a config;
//! - [`density_server::run_density_server`]: one region's φ (eq 6), patches and coverage status;
//! - [`controller::run_coverage_controller`]: one robot's Voronoi coverage + CBF-QP command;
//! - [`sim::run_swarm_sim`]: robot kinematics ṗ = u, `/clock`, poses, run record;
//! - [`viz::run_swarm_viz`]: RViz markers of regions, robots, sensing discs, Voronoi cells, trails.
//!
//! Each node's logic is a plain struct without I/O (`density_server::DensityCore`,
//! `controller::ControllerCore`, `sim::SimCore`: inputs in, outputs out, wall time passed in)
//! behind an async shell that only moves messages and time; every received sample passes
//! [`inbox::Inbox`] (decode, validate, count, rate-limited warning) and every step number a
//! [`window::StepWindow`]. Every node runs in-process from its library function (tests,
//! benchmarks); the binaries in `src/bin` are thin wrappers (argument parsing, logging, Context,
//! signals).
//!
//! Numbering: robots and regions are 1-based everywhere outside this crate's core calls (topic
//! names, node names, CLI flags, message id fields); coverage-core is 0-based. The conversion
//! happens only at the node boundary, in this crate.

pub mod allocator;
pub mod assignment;
pub mod bag;
pub mod bin_support;
pub mod bridge;
pub mod cli;
pub mod controller;
pub mod conv;
pub mod density_server;
pub mod diagnostics;
pub mod driver;
pub mod error;
pub mod inbox;
pub mod keystore;
pub mod operator;
pub mod params;
pub mod plan;
pub mod plan_collector;
pub mod qos;
pub mod refusal;
pub mod ros;
pub mod security;
pub mod sim;
#[cfg(test)]
mod test_support;
pub mod time;
pub mod topics;
pub mod viz;
pub mod window;

pub use error::NodeError;
