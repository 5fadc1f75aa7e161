//! The DDS side: an in-process node that subscribes the recorded topics and writes them into a
//! bag ([`run_bag_recorder`]), and swarm_sim's handle on it ([`SimBag`]).
//!
//! Each sample is decoded as its type and serialized again with the same CDR serializer the
//! nodes publish with, which gives back the bytes that went over the wire. Every reader is
//! reliable, with its writers' durability (so the latched assignments and grids come from the
//! writers' history) and a deep history, so a busy moment of the recorder's task costs no
//! samples.
//!
//! In lockstep swarm_sim does not leave step 0 before the recorder has every message of it (the
//! start-up re-sends of step 0 cover the recorder's late matching), and after the last step it
//! waits (up to the lockstep timeout) until the recorder has every message of the run. In
//! between the recorder does not hold the run back: its readers' history ([`READER_DEPTH`]
//! samples a topic) absorbs a busy moment of its task; a message that still goes missing is
//! counted ([`SorterCounts::missing`]) and warned about when the bag ends.

use super::sim_time::{SimTimeDiagnostics, SimView};
use super::sorter::{Flush, Sorted, Sorter, SorterCounts};
use super::writer::{BagError, BagSummary, BagWriter, CHUNK_BYTES};
use super::{every_steps, recorded, Rec, Schedule};
use crate::conv::StepClock;
use crate::error::NodeError;
use crate::ros::{fuse_shutdown, RosNode};
use crate::sim::{Mode, SimCore, SimOptions};
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::{RegionAssignment, RegionStatus};
use coverage_msgs::diagnostic_msgs::DiagnosticArray;
use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
use coverage_msgs::nav_msgs::OccupancyGrid;
use coverage_msgs::rosgraph_msgs::Clock;
use coverage_msgs::sensor_msgs::BatteryState;
use coverage_msgs::RosMessage;
use futures::stream::{select_all, BoxStream, StreamExt};
use ros2_client::qos::History;
use ros2_client::{Context, Subscription};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::HashMap;
use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;
use tokio::sync::watch;

/// Depth of the recorder's readers.
const READER_DEPTH: usize = 1024;

/// What to record.
#[derive(Clone, Debug, PartialEq)]
pub struct BagRecorderOptions {
    pub dir: PathBuf,
    pub robots: usize,
    pub regions: usize,
    /// Record `/robot_N/battery_state`.
    pub battery: bool,
    pub dt_s: f64,
    /// Lockstep: the run's schedule (canonical order, reproducible bytes); None: real time
    /// (steps are written once [`WINDOW_STEPS`] newer ones came).
    pub schedule: Option<Schedule>,
    pub chunk_bytes: u64,
    /// How long to wait for a writer of every recorded topic before recording anyway.
    pub ready_timeout: Duration,
    /// The recorder's node name (in `/`).
    pub node_name: String,
}

/// Real time: a step is written once the newest is this many steps later.
pub const WINDOW_STEPS: u64 = 64;

/// What the recorder did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecorderOutcome {
    pub summary: BagSummary,
    pub counts: SorterCounts,
    /// Samples that could not be decoded.
    pub undecodable: u64,
}

/// How far the recorder got: every scheduled message of the steps below `complete_below` is in.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Progress {
    pub ready: bool,
    pub complete_below: u64,
}

/// A message's stamp (the step it belongs to).
pub trait Stamped {
    fn stamp(&self) -> Time;
}

macro_rules! stamped_by_header {
    ($($t:ty),*) => { $(impl Stamped for $t { fn stamp(&self) -> Time { self.header.stamp } })* };
}
stamped_by_header!(
    RegionAssignment,
    PoseArray,
    PoseStamped,
    BatteryState,
    RegionStatus,
    TwistStamped,
    DiagnosticArray,
    OccupancyGrid
);
impl Stamped for Clock {
    fn stamp(&self) -> Time {
        self.clock
    }
}

/// Why a received sample has no payload to record.
#[derive(Debug, thiserror::Error)]
enum SampleError {
    #[error("{0:?}")]
    Read(ros2_client::ReadError),
    #[error(transparent)]
    Cdr(#[from] super::headless::CdrError),
}

/// One received sample: its topic, the step of its stamp and its CDR payload.
type Sample = (Rec, Result<(Time, Vec<u8>), SampleError>);

fn sample_stream<'a, M>(rec: Rec, sub: &'a Subscription<M>) -> BoxStream<'a, Sample>
where
    M: Stamped + Serialize + DeserializeOwned + Send + Sync + 'static,
{
    sub.async_stream()
        .map(move |r| {
            let v = r
                .map_err(SampleError::Read)
                .and_then(|(m, _)| super::headless::cdr(&m).map(|p| (m.stamp(), p)).map_err(SampleError::from));
            (rec, v)
        })
        .boxed()
}

/// The subscriptions of every recorded topic, by type.
#[derive(Default)]
struct Subs {
    assignments: Vec<(Rec, Subscription<RegionAssignment>)>,
    poses: Vec<(Rec, Subscription<PoseArray>)>,
    clock: Vec<(Rec, Subscription<Clock>)>,
    pose: Vec<(Rec, Subscription<PoseStamped>)>,
    battery: Vec<(Rec, Subscription<BatteryState>)>,
    status: Vec<(Rec, Subscription<RegionStatus>)>,
    cmd: Vec<(Rec, Subscription<TwistStamped>)>,
    diagnostics: Vec<(Rec, Subscription<DiagnosticArray>)>,
    grid: Vec<(Rec, Subscription<OccupancyGrid>)>,
}

impl Subs {
    fn streams(&self) -> Vec<BoxStream<'_, Sample>> {
        let mut v = Vec::new();
        macro_rules! add {
            ($($f:ident),*) => { $(for (r, s) in &self.$f { v.push(sample_stream(*r, s)); })* };
        }
        add!(assignments, poses, clock, pose, battery, status, cmd, diagnostics, grid);
        v
    }
}

/// The reader QoS of a recorded topic: its writers' profile with a deep history.
fn reader_qos(rec: Rec, regions: usize) -> ros2_client::QosProfile {
    rec.info(regions).qos.history(History::KeepLast { depth: READER_DEPTH })
}

fn subscribe<M: RosMessage + DeserializeOwned + 'static>(
    node: &mut RosNode,
    rec: Rec,
    regions: usize,
    into: &mut Vec<(Rec, Subscription<M>)>,
) -> Result<(), NodeError> {
    into.push((rec, node.subscription::<M>(&rec.topic(), &reader_qos(rec, regions))?));
    Ok(())
}

/// Records the topics of a run into `opts.dir` until `shutdown`, then ends the bag.
pub async fn run_bag_recorder(
    ctx: &Context,
    opts: BagRecorderOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<RecorderOutcome, NodeError> {
    run_bag_recorder_with(ctx, opts, shutdown, watch::channel(Progress::default()).0).await
}

/// [`run_bag_recorder`], reporting its progress on `progress`.
pub async fn run_bag_recorder_with(
    ctx: &Context,
    opts: BagRecorderOptions,
    shutdown: impl Future<Output = ()>,
    progress: watch::Sender<Progress>,
) -> Result<RecorderOutcome, NodeError> {
    let writer = create_writer(&opts)?;
    record_into(ctx, opts, writer, shutdown, progress).await
}

fn bag_err(e: BagError) -> NodeError {
    NodeError::Run(format!("bag: {e}"))
}

/// The bag of `opts`: its directory and MCAP file, with a channel per recorded topic.
pub fn create_writer(opts: &BagRecorderOptions) -> Result<BagWriter, NodeError> {
    let recs = recorded(opts.robots, opts.regions, opts.battery);
    BagWriter::create(&opts.dir, recs.iter().map(|r| r.info(opts.regions)).collect(), opts.chunk_bytes).map_err(bag_err)
}

/// Subscribes the recorded topics and writes them into `writer` until `shutdown`.
async fn record_into(
    ctx: &Context,
    opts: BagRecorderOptions,
    mut writer: BagWriter,
    shutdown: impl Future<Output = ()>,
    progress: watch::Sender<Progress>,
) -> Result<RecorderOutcome, NodeError> {
    let clock = StepClock::new(opts.dt_s).map_err(|e| NodeError::Usage(e.to_string()))?;
    let recs = recorded(opts.robots, opts.regions, opts.battery);
    let index: HashMap<Rec, usize> = recs.iter().enumerate().map(|(i, r)| (*r, i)).collect();
    let mut shutdown = fuse_shutdown(shutdown);
    let mut node = RosNode::new(ctx, "/", &opts.node_name)?;
    let mut subs = Subs::default();
    let l = opts.regions;
    for &r in &recs {
        match r {
            Rec::Assignments => subscribe(&mut node, r, l, &mut subs.assignments)?,
            Rec::Poses => subscribe(&mut node, r, l, &mut subs.poses)?,
            Rec::Clock => subscribe(&mut node, r, l, &mut subs.clock)?,
            Rec::Pose(_) => subscribe(&mut node, r, l, &mut subs.pose)?,
            Rec::Battery(_) => subscribe(&mut node, r, l, &mut subs.battery)?,
            Rec::Status(_) => subscribe(&mut node, r, l, &mut subs.status)?,
            Rec::Cmd(_) => subscribe(&mut node, r, l, &mut subs.cmd)?,
            Rec::Diagnostics => subscribe(&mut node, r, l, &mut subs.diagnostics)?,
            Rec::Grid(_) => subscribe(&mut node, r, l, &mut subs.grid)?,
        }
    }
    let mut sorter = Sorter::new(opts.schedule.map_or(Flush::Window(WINDOW_STEPS), Flush::Schedule), recs.clone());
    let mut undecodable = 0u64;
    let mut ready = false;
    let ready_deadline = tokio::time::Instant::now() + opts.ready_timeout;
    let mut poll = tokio::time::interval(Duration::from_millis(50));
    let names: Vec<String> = recs.iter().map(|r| r.topic()).collect();
    let mut failed: Option<BagError> = None;
    {
        let mut events = select_all(subs.streams());
        let mut write = |out: Vec<Sorted>, failed: &mut Option<BagError>| {
            for m in out {
                if failed.is_some() {
                    return;
                }
                if let Err(e) = writer.write(index[&m.rec], clock.stamp(m.step).to_nanos() as u64, &m.payload) {
                    *failed = Some(e);
                }
            }
        };
        loop {
            tokio::select! {
                _ = &mut shutdown => break,
                _ = poll.tick(), if !ready => {
                    let missing: Vec<&String> = names.iter().filter(|t| node.node.publisher_count(t) == 0).collect();
                    if missing.is_empty() || tokio::time::Instant::now() >= ready_deadline {
                        if !missing.is_empty() {
                            log::warn!("bag: no writer of {missing:?} after {:?}; recording anyway", opts.ready_timeout);
                        }
                        ready = true;
                        progress.send_modify(|p| p.ready = true);
                    }
                }
                Some((rec, r)) = events.next() => match r {
                    Ok((stamp, payload)) => {
                        let out = sorter.push(rec, clock.step(&stamp), payload);
                        write(out, &mut failed);
                        if let Some(e) = failed.take() {
                            return Err(bag_err(e));
                        }
                        let below = sorter.complete_below();
                        if below != progress.borrow().complete_below {
                            progress.send_modify(|p| p.complete_below = below);
                        }
                    }
                    Err(e) => {
                        undecodable += 1;
                        log::warn!("bag: {}: undecodable sample dropped: {e}", rec.topic());
                    }
                },
            }
        }
        let rest = sorter.drain();
        write(rest, &mut failed);
    }
    drop(subs);
    node.shutdown().await;
    if let Some(e) = failed {
        return Err(bag_err(e));
    }
    let summary = writer.finish().map_err(bag_err)?;
    let c = &sorter.counts;
    if c.missing > 0 || c.late > 0 {
        log::warn!(
            "bag {}: {} scheduled messages never came ({} steps incomplete), {} came after their step was written",
            opts.dir.display(),
            c.missing,
            c.incomplete_steps,
            c.late
        );
    }
    log::info!(
        "bag {}: {} messages, {:.1} MB, {} re-sent samples dropped",
        opts.dir.display(),
        summary.messages,
        summary.bytes as f64 / 1e6,
        c.duplicates
    );
    Ok(RecorderOutcome { summary, counts: sorter.counts.clone(), undecodable })
}

/// swarm_sim's recorder: started with `--bag DIR` once the plan is known, run as a task of
/// swarm_sim's process beside the simulator (which stays a synchronous [`crate::driver::NodeCore`]:
/// it only reads the recorder's progress).
pub struct SimBag {
    progress: watch::Receiver<Progress>,
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<Result<RecorderOutcome, NodeError>>,
    /// Lockstep: `/diagnostics` on sim time every this many steps.
    diag_every: Option<u64>,
    diag: SimTimeDiagnostics,
    /// The last step whose sim-time diagnostics went out.
    diag_sent: Option<u64>,
    lockstep: bool,
    wait_limit: Duration,
}

impl SimBag {
    /// Creates the bag `dir` of swarm_sim's run (its plan in `core`) and starts the recorder.
    /// Must be called inside a tokio runtime.
    pub fn start(ctx: &Context, dir: PathBuf, opts: &SimOptions, core: &SimCore) -> Result<SimBag, NodeError> {
        let lockstep = opts.mode == Mode::Lockstep;
        let dt = core.plan.dt_s;
        let diag_every = if lockstep { every_steps(opts.diagnostics_rate_hz, dt) } else { None };
        let schedule = lockstep.then(|| Schedule {
            robots: core.n(),
            regions: core.l(),
            steps: core.steps,
            clock_every: opts.clock_every.max(1),
            status_every: core.plan.record_every.max(1),
            diagnostics_every: diag_every,
            battery_every: core.battery.as_ref().map(|_| ((1.0 / dt).round() as u64).max(1)),
        });
        let ropts = BagRecorderOptions {
            dir,
            robots: core.n(),
            regions: core.l(),
            battery: core.battery.is_some(),
            dt_s: dt,
            schedule,
            chunk_bytes: CHUNK_BYTES,
            ready_timeout: opts.startup_timeout,
            node_name: "swarm_sim_bag_recorder".into(),
        };
        let writer = create_writer(&ropts)?;
        let (ptx, prx) = watch::channel(Progress::default());
        let (stop, mut srx) = watch::channel(false);
        let ctx = ctx.clone();
        let task = tokio::spawn(async move {
            let stopped = async move {
                let _ = srx.wait_for(|s| *s).await;
            };
            record_into(&ctx, ropts, writer, stopped, ptx).await
        });
        Ok(SimBag {
            progress: prx,
            stop,
            task,
            diag_every,
            diag: SimTimeDiagnostics::default(),
            diag_sent: None,
            lockstep,
            wait_limit: opts.lockstep_timeout,
        })
    }

    /// Whether `/diagnostics` follows sim time (lockstep) instead of its wall-clock timer.
    pub fn sim_time_diagnostics(&self) -> bool {
        self.diag_every.is_some()
    }

    /// Lockstep: whether swarm_sim may leave step k (the recorder has every message of step 0,
    /// so it matched every writer before the run went on; the start-up re-sends of step 0 cover
    /// its late matching).
    pub fn may_leave(&self, k: u64) -> bool {
        !self.lockstep || k > 0 || self.progress.borrow().complete_below > 0
    }

    /// Whether the recorder has every scheduled message of steps 0..=`steps` (lockstep).
    pub fn has_all(&self, steps: u64) -> bool {
        self.progress.borrow().complete_below > steps
    }

    /// Whether the run waits for the recorder before it ends (lockstep).
    pub fn lockstep(&self) -> bool {
        self.lockstep
    }

    /// The recorder stopped (an error: [`SimBag::finish`] returns it).
    pub fn stopped(&self) -> bool {
        self.task.is_finished()
    }

    /// The sim-time `/diagnostics` of the complete step `core.k`, once per step, if one is due
    /// (not the final step's: [`SimBag::final_diagnostics`]).
    pub fn diagnostics(&mut self, core: &SimCore, malformed: u64, foreign: u64) -> Option<DiagnosticArray> {
        let e = self.diag_every?;
        // Step 0's goes out again with its re-sends (the recorder may have matched late).
        let due = core.k.is_multiple_of(e) && core.k < core.steps && (core.k == 0 || self.diag_sent != Some(core.k));
        due.then(|| {
            self.diag_sent = Some(core.k);
            self.build(core, malformed, foreign, false)
        })
    }

    /// The final step's sim-time `/diagnostics` (lockstep runs that completed), with the run's
    /// solver counts.
    pub fn final_diagnostics(&mut self, core: &SimCore, malformed: u64, foreign: u64) -> Option<DiagnosticArray> {
        (self.diag_every.is_some() && core.out.completed).then(|| self.build(core, malformed, foreign, true))
    }

    fn build(&mut self, core: &SimCore, malformed: u64, foreign: u64, last: bool) -> DiagnosticArray {
        let qp = core.solver_counts();
        let o = &core.out;
        let view = SimView {
            step: core.k,
            dt_s: core.plan.dt_s,
            positions: &core.pos,
            speeds_mps: core.robots.iter().map(|r| r.speed_mps).collect(),
            clamped: core.robots.iter().map(|r| r.clamped).collect(),
            cmd_timeouts: core.robots.iter().map(|r| r.cmd_timeouts).collect(),
            zeta_parts: &core.zeta_parts,
            min_distance_m: core.min_distance(),
            too_close_steps: o.too_close_steps,
            outside_field_steps: o.outside_field_steps,
            // stale_dropped (late answers to re-sent poses) depends on timing: left out.
            counters: [o.cmd_timeouts, o.status_timeouts, o.nonfinite_cmds, malformed, 0, foreign],
            qp: last.then_some(&qp[..]),
        };
        self.diag.build(&view, core.clock.stamp(core.k))
    }

    /// Ends the recording after the run: when the run `completed` (lockstep), first waits (up to
    /// the lockstep timeout) until the recorder has every message of its `steps + 1` steps; then
    /// ends the bag.
    pub async fn finish(mut self, completed: bool, steps: u64) -> Result<RecorderOutcome, NodeError> {
        if self.lockstep && completed {
            let all = steps + 1;
            let wait = self.progress.wait_for(|p| p.complete_below >= all);
            if tokio::time::timeout(self.wait_limit, wait).await.is_err() {
                log::warn!("bag: the recorder did not get every message of the run within {:?}", self.wait_limit);
            }
        }
        let _ = self.stop.send(true);
        self.task.await.map_err(|e| NodeError::Run(format!("bag recorder: {e}")))?
    }
}
