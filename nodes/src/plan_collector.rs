//! One complete plan version from its region samples on `/swarm/region_assignments`: what a
//! backend (swarm_sim, crazyflie_bridge) waits for before its first step.

use crate::assignment::{plan_from, AssignmentError};
use coverage_core::layer1::Layer1Plan;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;
use std::collections::BTreeMap;

/// Plan versions collected at once; a sample of a further version displaces the lowest, so
/// samples of ever new versions cannot grow the collection.
pub const MAX_PENDING_VERSIONS: usize = 8;

/// The plan a run was started for (`--scenario`, `--regions`, `--start`).
#[derive(Clone, Debug, PartialEq)]
pub struct Expected {
    pub scenario: String,
    pub l: usize,
    pub start: usize,
}

impl From<(String, usize, usize)> for Expected {
    fn from((scenario, l, start): (String, usize, usize)) -> Expected {
        Expected { scenario, l, start }
    }
}

/// Why a complete set of samples is not the plan.
#[derive(Debug, thiserror::Error)]
pub enum PlanRefused {
    /// The samples do not make a plan (the collection of that version is dropped).
    #[error(transparent)]
    Assignment(#[from] AssignmentError),
    /// A plan, but not the one this run was started with.
    #[error(
        "the assignments on {topic} are for scenario '{scenario}', ℓ = {l}, start {start}, not the '{}', ℓ = {}, \
         start {} this run was started with (another allocator on this ROS_DOMAIN_ID?)",
        expected.scenario,
        expected.l,
        expected.start,
        topic = crate::topics::ASSIGNMENTS
    )]
    NotExpected { scenario: String, l: usize, start: usize, expected: Expected },
}

/// Region samples by plan version until one version is complete.
#[derive(Debug, Default)]
pub struct PlanCollector {
    by_version: BTreeMap<u32, BTreeMap<u32, RegionAssignment>>,
    expect: Option<Expected>,
}

impl PlanCollector {
    pub fn new(expect: Option<Expected>) -> PlanCollector {
        PlanCollector { by_version: BTreeMap::new(), expect }
    }

    /// Takes one sample: `Ok(Some(plan))` once every region of its version is in (the collection
    /// is then emptied), `Ok(None)` while regions are missing.
    pub fn take(&mut self, a: &RegionAssignment) -> Result<Option<Layer1Plan>, PlanRefused> {
        if !self.by_version.contains_key(&a.plan_version) && self.by_version.len() >= MAX_PENDING_VERSIONS {
            self.by_version.pop_first();
        }
        let set = self.by_version.entry(a.plan_version).or_default();
        set.insert(a.region_index, a.clone());
        if set.len() != a.region_count as usize {
            return Ok(None);
        }
        let msgs: Vec<RegionAssignment> = set.values().cloned().collect();
        let plan = match plan_from(&msgs) {
            Ok(p) => p,
            Err(e) => {
                self.by_version.remove(&a.plan_version);
                return Err(e.into());
            }
        };
        self.by_version.clear();
        if let Some(x) = &self.expect {
            if plan.scenario != x.scenario || plan.l() != x.l || plan.start != x.start {
                return Err(PlanRefused::NotExpected {
                    scenario: plan.scenario.clone(),
                    l: plan.l(),
                    start: plan.start,
                    expected: x.clone(),
                });
            }
        }
        Ok(Some(plan))
    }

    /// Plan versions being collected.
    pub fn pending(&self) -> usize {
        self.by_version.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assignment::assignment_messages;
    use coverage_msgs::builtin_interfaces::Time;

    /// The arena's plan (ℓ = 2), one sample per region.
    fn plan_msgs() -> Vec<RegionAssignment> {
        let (_, _, plan) = crate::test_support::arena();
        assignment_messages(&plan, Time::ZERO)
    }

    #[test]
    fn a_plan_once_every_region_of_its_version_is_in() {
        let msgs = plan_msgs();
        assert_eq!(msgs.len(), 2);
        let mut c = PlanCollector::new(None);
        assert!(c.take(&msgs[1]).unwrap().is_none());
        let p = c.take(&msgs[0]).unwrap().expect("complete");
        assert_eq!((p.l(), p.scenario.as_str()), (2, "arena"));
        assert_eq!(c.pending(), 0);
    }

    #[test]
    fn samples_of_ever_new_versions_stay_bounded() {
        let msgs = plan_msgs();
        let mut c = PlanCollector::new(None);
        for v in 0..1000u32 {
            let mut a = msgs[0].clone();
            a.plan_version = 100 + v;
            assert!(c.take(&a).unwrap().is_none());
        }
        assert_eq!(c.pending(), MAX_PENDING_VERSIONS);
        // The newest version still completes.
        let mut b = msgs[1].clone();
        b.plan_version = 1099;
        let mut a = msgs[0].clone();
        a.plan_version = 1099;
        c.take(&a).unwrap();
        assert!(c.take(&b).unwrap().is_some());
    }

    #[test]
    fn a_plan_of_another_run_is_refused_naming_both() {
        let msgs = plan_msgs();
        let mut c = PlanCollector::new(Some(Expected { scenario: "arena".into(), l: 3, start: 0 }));
        c.take(&msgs[0]).unwrap();
        let e = c.take(&msgs[1]).unwrap_err().to_string();
        assert!(e.contains("ℓ = 2") && e.contains("ℓ = 3") && e.contains("another allocator"), "{e}");
    }
}
