//! coverage-swarm: the `swarm` command line — layer-1 allocation, the headless experiment
//! runner that reproduces the paper's Section VI, its records, summary and figures, and the process
//! launcher for the ROS 2 nodes (`swarm launch`).

pub mod adaptive;
pub mod allocate;
pub mod cli;
pub mod figures;
pub mod launch;
pub mod raster_bias;
pub mod runs;
pub mod safety;
pub mod summary;

pub use coverage_core::{experiment, fig8, record};
