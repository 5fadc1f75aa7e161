//! swarm_sim's `--bag`: the hook the run's recorder starts from and is handed back in, and
//! ending the bag after the run.

use super::core::SimOutcome;
use crate::bag::recorder::SimBag;
use crate::error::NodeError;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// What `--bag` needs beside the options: the context the recorder's node joins, and the slot the
/// recorder is handed back in when the run ends (success or failure), to end the bag.
#[derive(Clone)]
pub struct BagHook {
    pub ctx: ros2_client::Context,
    pub dir: PathBuf,
    pub handed: Arc<Mutex<Option<SimBag>>>,
}

impl BagHook {
    /// The hook for a bag in `dir`, which must not exist yet (a bag directory is never
    /// overwritten).
    pub fn new(ctx: &ros2_client::Context, dir: PathBuf) -> Result<BagHook, NodeError> {
        if dir.exists() {
            return Err(NodeError::Usage(format!(
                "--bag {}: already exists (a bag directory is never overwritten); choose another or remove it",
                dir.display()
            )));
        }
        Ok(BagHook { ctx: ctx.clone(), dir, handed: Default::default() })
    }

    /// Ends the bag whatever the run's outcome `out`: after a complete run once it has all of it.
    pub async fn end(self, out: &Result<SimOutcome, NodeError>) -> Result<(), NodeError> {
        let Some(b) = self.handed.lock().unwrap_or_else(|e| e.into_inner()).take() else { return Ok(()) };
        let (completed, steps) = out.as_ref().map_or((false, 0), |o| (o.completed, o.steps));
        b.finish(completed, steps).await.map(|_| ())
    }
}
