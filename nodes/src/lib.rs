//! coverage-nodes: the ROS 2 node system of coverage-swarm over ros2-client / RustDDS.
//!
//! Five nodes wrap coverage-core and add nothing algorithmic (see `README.md` for the topic graph):
//! - [`sim::run_swarm_sim`]: robot kinematics ṗ = u, `/clock`, poses, run record;
//! - [`allocator::run_task_allocator`]: layer 1 (prepare + allocate_start), latched region assignments;
//! - [`density_server::run_density_server`]: one region's φ (eq 6), patches and coverage status;
//! - [`controller::run_coverage_controller`]: one robot's Voronoi coverage + CBF-QP command;
//! - [`viz::run_swarm_viz`]: RViz markers of regions, robots, sensing discs, Voronoi cells, trails.
//!
//! Every node runs in-process from its library function (tests, benchmarks); the binaries in
//! `src/bin` are thin wrappers (argument parsing, logging, Context, signals).
//!
//! Numbering: robots and regions are 1-based everywhere outside this crate's core calls (topic
//! names, node names, CLI flags, message id fields); coverage-core is 0-based. The conversion
//! happens only at the node boundary, in this crate.

pub mod allocator;
pub mod bin_support;
pub mod cli;
pub mod controller;
pub mod conv;
pub mod density_server;
pub mod diagnostics;
pub mod error;
pub mod params;
pub mod plan;
pub mod qos;
pub mod ros;
pub mod sim;
pub mod viz;

pub use error::NodeError;
