//! Reads a bag of a run back into its run record (what `swarm figures --bag` plots): layer 1
//! from the assignments of plan version 1, the samples every record interval from
//! `/swarm/poses` and the region statuses (ζ = Σ∫φ / Σ∫φ̂), the travel from the commands (clamped
//! to the actuator box and integrated as swarm_sim does), the smallest distance from every step's
//! poses, and the solver counts from the final step's `/diagnostics`. The reader is any MCAP
//! reader's linear pass: a bag cut short (a killed recorder, no summary) reads up to its last
//! complete chunk, and [`BagRun::truncated`] says where it stopped.

use super::writer::CDR_LE_HEADER;
use super::Rec;
use crate::assignment::{plan_from, AssignmentError};
use crate::conv::{positions, velocity, StepClock};
use crate::topics;
use coverage_core::cbf::CbfStats;
use coverage_core::experiment::Recorder;
use coverage_core::geom::{v2, Vec2};
use coverage_core::record::RunRecord;
use coverage_core::steps::StepPlan;
use coverage_core::world::{integrate, min_pairwise_distance, zeta};
use coverage_msgs::coverage_swarm_msgs::{RegionAssignment, RegionStatus};
use coverage_msgs::diagnostic_msgs::DiagnosticArray;
use coverage_msgs::geometry_msgs::{PoseArray, TwistStamped};
use ros2_client::dds::rustdds::{no_key::DeserializerAdapter, CDRDeserializerAdapter, RepresentationIdentifier};
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why a bag could not be read as a run.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{0}: no .mcap file (a bag directory holds metadata.yaml and NAME_0.mcap)")]
    NoFile(PathBuf),
    #[error("{0}: more than one .mcap file; name the file")]
    Split(PathBuf),
    #[error("{path}: {message}")]
    Bag { path: PathBuf, message: String },
}

/// A run read from a bag.
#[derive(Clone, Debug, PartialEq)]
pub struct BagRun {
    pub record: RunRecord,
    pub file: PathBuf,
    pub messages: u64,
    /// Why reading stopped before the end of the file (a bag without summary), if it did.
    pub truncated: Option<String>,
}

/// The MCAP file of a bag directory (from `metadata.yaml`, else its only `.mcap`), or `path` itself.
pub fn mcap_file(path: &Path) -> Result<PathBuf, ReadError> {
    if !path.is_dir() {
        return Ok(path.to_owned());
    }
    let meta = path.join("metadata.yaml");
    if let Ok(text) = std::fs::read_to_string(&meta) {
        let v: serde_norway::Value = serde_norway::from_str(&text)
            .map_err(|e| ReadError::Bag { path: meta.clone(), message: format!("not YAML: {e}") })?;
        if let Some(f) = v["rosbag2_bagfile_information"]["relative_file_paths"][0].as_str() {
            return Ok(path.join(f));
        }
    }
    let io = |source| ReadError::Io { path: path.to_owned(), source };
    let mut found: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    match found.len() {
        0 => Err(ReadError::NoFile(path.to_owned())),
        1 => Ok(found.remove(0)),
        _ => Err(ReadError::Split(path.to_owned())),
    }
}

/// The recorded topic of a topic name.
pub fn rec_of(topic: &str) -> Option<Rec> {
    let num = |prefix: &str, suffix: &str| -> Option<usize> {
        let n: usize = topic.strip_prefix(prefix)?.strip_suffix(suffix)?.parse().ok()?;
        n.checked_sub(1)
    };
    Some(match topic {
        topics::ASSIGNMENTS => Rec::Assignments,
        topics::POSES => Rec::Poses,
        topics::CLOCK => Rec::Clock,
        topics::DIAGNOSTICS => Rec::Diagnostics,
        _ => {
            if let Some(i) = num("/robot_", "/pose") {
                Rec::Pose(i)
            } else if let Some(i) = num("/robot_", "/battery_state") {
                Rec::Battery(i)
            } else if let Some(i) = num("/robot_", "/cmd_vel") {
                Rec::Cmd(i)
            } else if let Some(j) = num("/region_", "/status") {
                Rec::Status(j)
            } else if let Some(j) = num("/region_", "/density_grid") {
                Rec::Grid(j)
            } else {
                return None;
            }
        }
    })
}

/// Why a message of a bag does not decode.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("not little-endian plain CDR")]
    NotCdrLe,
    #[error("no CDR payload")]
    NoPayload,
    /// The payload is not a message of the type.
    #[error("{0:?}")]
    Cdr(ros2_client::dds::rustdds::cdr_encoding::Error),
}

/// A message of the bag decoded as `M` (CDR, little endian, after the encapsulation header).
pub fn decode<M: DeserializeOwned>(data: &[u8]) -> Result<M, DecodeError> {
    let payload = data.strip_prefix(&CDR_LE_HEADER[..2]).ok_or(DecodeError::NotCdrLe)?;
    let payload = payload.get(2..).ok_or(DecodeError::NoPayload)?;
    CDRDeserializerAdapter::<M>::from_bytes(payload, RepresentationIdentifier::CDR_LE).map_err(DecodeError::Cdr)
}

/// Why the messages of a bag do not make a run record.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("no {} of plan version 1", topics::ASSIGNMENTS)]
    NoPlan,
    #[error("{}: {error}", topics::ASSIGNMENTS)]
    Plan {
        #[from]
        error: AssignmentError,
    },
    #[error("no {}", topics::POSES)]
    NoPoses,
    #[error("{}: step {step} is missing", topics::POSES)]
    MissingStep { step: u64 },
    #[error("{} of step {step}: {poses} poses for {robots} robots", topics::POSES)]
    PoseCount { step: u64, poses: usize, robots: usize },
    /// `region` is 0-based; the message names the topic (1-based).
    #[error("no /region_{}/status of step {step}", region + 1)]
    NoStatus { region: usize, step: u64 },
    /// `robot` is 0-based; the message names the topic (1-based).
    #[error("no /robot_{}/cmd_vel of step {step}", robot + 1)]
    NoCommand { robot: usize, step: u64 },
}

/// What the record needs, gathered from the messages.
#[derive(Default)]
struct Gathered {
    assignments: BTreeMap<u32, BTreeMap<u32, RegionAssignment>>,
    poses: BTreeMap<u64, Vec<Vec2>>,
    status: BTreeMap<(u64, usize), (f64, f64)>,
    cmds: BTreeMap<(u64, usize), Vec2>,
    last_diag: Option<(u64, DiagnosticArray)>,
}

/// Reads the run of a bag directory or MCAP file.
pub fn read_run(path: &Path) -> Result<BagRun, ReadError> {
    let file = mcap_file(path)?;
    let bytes = std::fs::read(&file).map_err(|source| ReadError::Io { path: file.clone(), source })?;
    let bad = |message: String| ReadError::Bag { path: file.clone(), message };
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| bad(format!("not an MCAP file: {e}")))?;
    let mut g = Gathered::default();
    let (mut messages, mut truncated) = (0u64, None);
    let mut steps_of_poses: Option<StepClock> = None;
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                truncated = Some(e.to_string());
                break;
            }
        };
        messages += 1;
        let Some(rec) = rec_of(&m.channel.topic) else { continue };
        let what = |e: DecodeError| bad(format!("{} at {} ns: {e}", m.channel.topic, m.log_time));
        match rec {
            Rec::Assignments => {
                let a: RegionAssignment = decode(&m.data).map_err(what)?;
                if steps_of_poses.is_none() {
                    steps_of_poses = StepClock::new(a.dt_s).ok();
                }
                g.assignments.entry(a.plan_version).or_default().insert(a.region_index, a);
            }
            Rec::Poses | Rec::Status(_) | Rec::Cmd(_) | Rec::Diagnostics => {
                let Some(clock) = steps_of_poses else {
                    return Err(bad(format!("{} before any {}", m.channel.topic, topics::ASSIGNMENTS)));
                };
                let step_of = |t: &coverage_msgs::builtin_interfaces::Time| {
                    clock.step(t).ok_or_else(|| bad(format!("{}: stamp {t:?} is not a step", m.channel.topic)))
                };
                match rec {
                    Rec::Poses => {
                        let p: PoseArray = decode(&m.data).map_err(what)?;
                        g.poses.insert(step_of(&p.header.stamp)?, positions(&p));
                    }
                    Rec::Status(j) => {
                        let s: RegionStatus = decode(&m.data).map_err(what)?;
                        g.status.insert((s.step, j), (s.density_integral, s.model_integral));
                    }
                    Rec::Cmd(i) => {
                        let c: TwistStamped = decode(&m.data).map_err(what)?;
                        g.cmds.insert((step_of(&c.header.stamp)?, i), velocity(&c));
                    }
                    _ => {
                        let d: DiagnosticArray = decode(&m.data).map_err(what)?;
                        let k = step_of(&d.header.stamp)?;
                        if g.last_diag.as_ref().is_none_or(|(s, _)| k >= *s) {
                            g.last_diag = Some((k, d));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    let record = record_of(&mut g, truncated.is_some()).map_err(|e| bad(e.to_string()))?;
    Ok(BagRun { record, file, messages, truncated })
}

/// The solver counts of robot i in a diagnostics message (the final step's carries them).
fn qp_of(d: &DiagnosticArray, robot: usize) -> Option<CbfStats> {
    let name = format!("coverage_swarm: robot_{}", robot + 1);
    let s = d.status.iter().find(|s| s.name == name)?;
    let get = |k: &str| s.values.iter().find(|kv| kv.key == k).and_then(|kv| kv.value.parse::<u64>().ok());
    Some(CbfStats {
        solves: get("qp_solves")?,
        clamped: get("qp_clamped")?,
        solved: get("qp_solved")?,
        almost_solved: get("qp_almost_solved")?,
        fallbacks: get("qp_fallbacks")?,
        binding_rows_total: get("qp_binding_rows_total")?,
        max_iterations: u32::try_from(get("qp_max_iterations")?).ok()?,
    })
}

fn record_of(g: &mut Gathered, truncated: bool) -> Result<RunRecord, RecordError> {
    let first = g.assignments.get(&1).ok_or(RecordError::NoPlan)?;
    let msgs: Vec<RegionAssignment> = first.values().cloned().collect();
    let plan = plan_from(&msgs)?;
    let (n, l) = (plan.robots(), plan.l());
    let dt = plan.dt_s;
    let every = plan.record_every.max(1);
    if truncated {
        // A bag cut short may end inside its last step: the run ends at the last step whose
        // poses and (on a record step) every region's status are in.
        while let Some(&k) = g.poses.keys().next_back() {
            if !k.is_multiple_of(every) || (0..l).all(|j| g.status.contains_key(&(k, j))) {
                break;
            }
            g.poses.remove(&k);
        }
    }
    let steps = *g.poses.keys().next_back().ok_or(RecordError::NoPoses)?;
    if let Some(step) = (0..=steps).find(|k| !g.poses.contains_key(k)) {
        return Err(RecordError::MissingStep { step });
    }
    let mut r = plan.record_skeleton(steps as f64 * dt);
    let schedule = StepPlan { steps, record_every: every };
    let umax = plan.control.cbf.max_speed_mps;
    let mut rec = Recorder::new(n, l);
    let mut parts = vec![(0.0, 0.0); l];
    let mut travel = vec![0.0; n];
    let mut min_d = f64::INFINITY;
    for (&k, pos) in &g.poses {
        if pos.len() != n {
            return Err(RecordError::PoseCount { step: k, poses: pos.len(), robots: n });
        }
        min_d = min_d.min(min_pairwise_distance(pos));
        if k.is_multiple_of(every) {
            for (j, p) in parts.iter_mut().enumerate() {
                *p = *g.status.get(&(k, j)).ok_or(RecordError::NoStatus { region: j, step: k })?;
            }
        }
        if schedule.records(k) {
            let (z, per) = zeta(&parts);
            rec.sample(k as f64 * dt, z, &per, pos);
        }
        if k < steps {
            for (i, t) in travel.iter_mut().enumerate() {
                let u = *g.cmds.get(&(k, i)).ok_or(RecordError::NoCommand { robot: i, step: k })?;
                let mut p = v2(0.0, 0.0);
                integrate(&mut p, t, v2(u.x.clamp(-umax, umax), u.y.clamp(-umax, umax)), dt);
            }
        }
    }
    r.samples = rec.samples;
    r.travel_m = travel;
    r.min_distance_m = min_d;
    r.qp = match &g.last_diag {
        Some((k, d)) if *k == steps => (0..n).map(|i| qp_of(d, i).unwrap_or_default()).collect(),
        _ => vec![CbfStats::default(); n],
    };
    r.engine = "bag".into();
    r.wall_time_s = 0.0;
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_names_map_back_to_their_records() {
        for r in super::super::recorded(12, 3, true) {
            assert_eq!(rec_of(&r.topic()), Some(r), "{}", r.topic());
        }
        assert_eq!(rec_of("/robot_0/pose"), None);
        assert_eq!(rec_of("/robot_x/pose"), None);
        assert_eq!(rec_of("/swarm/markers"), None);
    }
}
