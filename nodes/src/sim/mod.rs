//! `swarm_sim`: the robots' kinematics ṗ = u, the simulation clock and the run record.
//!
//! It learns the plan (team, bases, regions, step, actuator box) from the allocator's
//! assignments, then runs. Lockstep (default): at step k it publishes `/swarm/poses`, `/clock`
//! and every `/robot_N/pose` (stamp k·dt), then waits for every robot's `/robot_N/cmd_vel`
//! stamped k·dt and, at the record-interval steps, every region's `/region_J/status` of step k
//! (the logic is [`SimCore`]: the same kinematics as the headless `World`, hence the same
//! trajectory as `run_one`). Step 0 is re-sent every `resend` until everyone has answered it
//! once (start-up: late subscribers miss volatile samples), within `startup_timeout`; after the
//! last step its poses are re-sent once more so every controller reports its final solver counts.
//!
//! `/clock` goes out with every step's poses, or every `clock_every` steps. In real-time mode it
//! goes out half a period after the step's poses instead: every ros2-client node's spinner
//! subscribes `/clock`, so a sample sent with the poses would wake every process of the graph just
//! when the density servers and controllers are working on the step.
//!
//! Real-time: steps on a wall timer of `1/rate_hz` (tokio interval with
//! `MissedTickBehavior::Skip`: a late tick is not bursted to catch up; the missed ticks are
//! counted and sim time falls behind wall time) using the latest command per robot.

pub mod bag;
pub mod core;
pub mod gate;
pub mod options;
pub mod record;
pub mod run;

pub use self::bag::BagHook;
pub use self::core::{SimCore, SimOutcome, SimSetupError, Suspect, Wait};
pub use self::options::{sim_param_table, Mode, SimOptions};
pub use self::record::write_record;
pub use self::run::{Phase, SimInput, SimNode};

use crate::driver::{drive, NodeDecl};
use crate::error::NodeError;
use crate::topics;
use ros2_client::Context;
use std::future::Future;

/// Runs the simulation until the duration is reached (or `shutdown`), then writes the record.
pub async fn run_swarm_sim(
    ctx: &Context,
    mut opts: SimOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<SimOutcome, NodeError> {
    let table = sim_param_table(&opts)?;
    opts.take_live(&table);
    let record = opts.record.clone();
    // swarm_sim is the /clock source: it runs on wall time.
    let decl = NodeDecl::new(&opts.ros, topics::node_name(topics::SWARM_SIM_NODE), table).on_wall_time();
    let hook = opts.bag.clone().map(|dir| BagHook::new(ctx, dir)).transpose()?;
    let mut node = SimNode::new(opts);
    if let Some(h) = &hook {
        node = node.with_bag(h.clone());
    }
    let out = drive(ctx, decl, node, shutdown).await.and_then(|r| r);
    let recorded = match hook {
        Some(h) => h.end(&out).await,
        None => Ok(()),
    };
    let out = out?;
    recorded?;
    if let Some(path) = &record {
        write_record(path, &out.record)?;
    }
    Ok(out)
}
