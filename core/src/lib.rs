//! coverage-core: the two-layer persistent-monitoring method as pure library code.
//!
//! Layer 1 (offline task allocation): [`targets`] → [`kmeans`] → [`region`] (convex hulls) →
//! [`maco`] (modified ant colony optimisation, plus an exhaustive optimum for small n).
//! Layer 2 (persistent monitoring): [`density`] (eqs 5–6 on a raster), [`coverage`]
//! (Voronoi ∩ sensing disc, eqs 7–8), [`cbf`] (CBF-QP with Clarabel), [`world`] (the
//! step-by-step engine that the headless runner and the ROS 2 nodes share).
//!
//! Nothing here opens a socket or reads a clock: time is always an explicit `dt`.

pub mod adaptive;
pub mod auto_l;
pub mod battery;
pub mod cbf;
pub mod config;
pub mod coverage;
pub mod density;
pub mod error;
pub mod experiment;
pub mod fig8;
pub mod geom;
pub mod kmeans;
pub mod layer1;
pub mod maco;
pub mod metrics;
pub mod par;
pub mod raster;
pub mod record;
pub mod region;
pub mod rng;
pub mod sensing;
pub mod steps;
pub mod targets;
pub mod world;

pub use error::ConfigError;
pub use geom::{v2, ConvexPolygon, Field, GridCell, Vec2};
