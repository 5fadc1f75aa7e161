//! swarm_viz's logic without I/O: the assignments of one team in, the robots' recent positions
//! kept, one MarkerArray per tick out ([`swarm_markers`]).

use super::markers::{marker_array_bytes, swarm_markers, Trails, VizInput, SAMPLE_LIMIT_BYTES, TRAIL_EVERY_S};
use crate::conv::positions;
use crate::refusal::Refusal;
use crate::topics::{MARKERS, POSES};
use coverage_core::geom::Vec2;
use coverage_msgs::builtin_interfaces::Time;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use coverage_msgs::geometry_msgs::PoseArray;
use coverage_msgs::visualization_msgs::MarkerArray;
use ros2_client::ParameterValue;

/// Counters of one swarm_viz run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VizOutcome {
    /// MarkerArrays published.
    pub published: u64,
    /// Ticks that built nothing because no subscriber was discovered.
    pub unmatched_ticks: u64,
    /// Malformed samples dropped (assignments, poses).
    pub malformed: u64,
}

/// One received sample of swarm_viz.
pub enum VizEvent {
    Assignment(Box<RegionAssignment>),
    Poses(PoseArray),
}

/// What swarm_viz knows of the run.
pub struct VizCore {
    /// n and ℓ from the first assignment.
    team: Option<(usize, usize)>,
    /// The latest assignment of each region, region order.
    assignments: Vec<RegionAssignment>,
    latest: Option<(Time, Vec<Vec2>)>,
    trails: Trails,
    warned_size: bool,
    pub out: VizOutcome,
}

impl VizCore {
    /// Trajectories of `trail_s` sim seconds.
    pub fn new(trail_s: f64) -> VizCore {
        VizCore {
            team: None,
            assignments: Vec::new(),
            latest: None,
            trails: Trails::new(trail_s, TRAIL_EVERY_S),
            warned_size: false,
            out: VizOutcome::default(),
        }
    }

    /// The team size n, once an assignment came.
    pub fn robots(&self) -> Option<usize> {
        self.team.map(|(n, _)| n)
    }

    /// A validated assignment: kept as its region's latest if it is of the team of the first
    /// one. Returns the parameters to learn (the plan's, from the first assignment).
    pub fn on_assignment(&mut self, a: RegionAssignment) -> Result<Vec<(&'static str, ParameterValue)>, Refusal> {
        let mut learned = Vec::new();
        let (n, l) = match self.team {
            Some(t) => t,
            None => {
                learned.extend(crate::params::plan_values(&a));
                *self.team.insert((a.robot_count as usize, a.region_count as usize))
            }
        };
        if a.robot_count as usize != n || a.region_count as usize != l {
            return Err(Refusal::OtherTeam {
                region: a.region_index,
                robots: a.robot_count,
                regions: a.region_count,
                n,
                l,
            });
        }
        if !self.assignments.iter().any(|b| b.region_index == a.region_index) {
            log::info!("region {}: robots {:?}", a.region_index, a.robot_ids);
        }
        self.assignments.retain(|b| b.region_index != a.region_index);
        self.assignments.push(a);
        self.assignments.sort_by_key(|b| b.region_index);
        Ok(learned)
    }

    /// The pose samples received since the last tick, in order: those of the team's size extend
    /// the trails and become the latest; the others are counted and warned about.
    pub fn take_poses(&mut self, samples: impl IntoIterator<Item = PoseArray>) {
        let Some(n) = self.robots() else { return };
        for p in samples {
            if p.poses.len() != n {
                self.out.malformed += 1;
                log::warn!("{POSES}: dropped: {} poses, expected {n}", p.poses.len());
                continue;
            }
            let pos = positions(&p);
            self.trails.push(p.header.stamp.to_secs_f64(), &pos);
            self.latest = Some((p.header.stamp, pos));
        }
    }

    /// The markers of the latest positions (None before the first), counted as published; the
    /// first array above [`SAMPLE_LIMIT_BYTES`] is warned about.
    pub fn markers(&mut self) -> Option<MarkerArray> {
        let (stamp, pos) = self.latest.as_ref()?;
        let m = swarm_markers(&VizInput {
            stamp: *stamp,
            assignments: &self.assignments,
            positions: pos,
            trails: &self.trails,
        });
        if !self.warned_size && marker_array_bytes(&m) > SAMPLE_LIMIT_BYTES {
            self.warned_size = true;
            log::warn!("{MARKERS}: ~{} B per sample exceeds {SAMPLE_LIMIT_BYTES} B", marker_array_bytes(&m));
        }
        self.out.published += 1;
        Some(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::pose_array;

    fn assignments() -> (Vec<RegionAssignment>, Vec<Vec2>) {
        let (_, _, plan) = crate::test_support::paper(3, 0);
        (crate::assignment::assignment_messages(&plan, Time::ZERO), plan.bases.clone())
    }

    #[test]
    fn the_first_assignment_sets_the_team_and_teaches_the_plan() {
        let (msgs, _) = assignments();
        let mut c = VizCore::new(20.0);
        assert_eq!(c.robots(), None);
        let learned = c.on_assignment(msgs[1].clone()).unwrap();
        assert_eq!(learned, crate::params::plan_values(&msgs[1]).to_vec());
        assert_eq!(c.robots(), Some(6));
        assert!(c.on_assignment(msgs[0].clone()).unwrap().is_empty(), "learned once");
        c.on_assignment(msgs[0].clone()).unwrap();
        assert_eq!(
            c.assignments.iter().map(|a| a.region_index).collect::<Vec<_>>(),
            [1, 2],
            "one per region, in order"
        );
        let mut other = msgs[2].clone();
        other.robot_count = 7;
        let e = c.on_assignment(other).unwrap_err();
        assert!(matches!(e, Refusal::OtherTeam { robots: 7, n: 6, l: 3, .. }), "{e}");
        assert_eq!(c.assignments.len(), 2);
    }

    #[test]
    fn markers_follow_the_latest_poses_of_the_teams_size() {
        let (msgs, bases) = assignments();
        let mut c = VizCore::new(20.0);
        c.take_poses([pose_array(&bases, Time::ZERO)]);
        assert!(c.latest.is_none(), "no team yet: nothing taken");
        for a in msgs {
            c.on_assignment(a).unwrap();
        }
        assert!(c.markers().is_none(), "no poses yet");
        let stamp = Time { sec: 3, nanosec: 0 };
        c.take_poses([pose_array(&bases[..5], Time::ZERO), pose_array(&bases, stamp)]);
        assert_eq!(c.out.malformed, 1, "five poses for six robots");
        assert_eq!(c.latest.as_ref().map(|(t, _)| *t), Some(stamp));
        let m = c.markers().expect("markers");
        assert!(!m.markers.is_empty());
        assert_eq!(c.out.published, 1);
    }
}
