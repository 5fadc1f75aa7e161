//! The allocator's log lines, built without I/O: a plan version's announcement and its regions,
//! and the re-allocation settings at start.

use coverage_core::adaptive::UNASSIGNED;
use coverage_core::config::adaptive::ReallocationConfig;
use coverage_core::layer1::Layer1Plan;
use coverage_msgs::coverage_swarm_msgs::RegionAssignment;

/// A new plan version (warned: the team changes): why, the version, ℓ and its robots (1-based).
pub fn version_line(p: &Layer1Plan, why: &str) -> String {
    let members: Vec<usize> = (0..p.robots()).filter(|&i| p.region_of_robot[i] != UNASSIGNED).map(|i| i + 1).collect();
    format!("{why}: plan version {} with ℓ = {} for robots {members:?}", p.version, p.l())
}

/// A region of the first plan: its robots, area and the allocation's efficiency.
pub fn region_line(m: &RegionAssignment) -> String {
    format!(
        "region {}/{}: robots {:?}, area {:.2} m², ε(M-ACO) = {:.4}",
        m.region_index, m.region_count, m.robot_ids, m.area_m2, m.maco_efficiency
    )
}

/// A region of a later plan version, under its [`version_line`].
pub fn region_brief(m: &RegionAssignment) -> String {
    format!("  region {}/{}: robots {:?}", m.region_index, m.region_count, m.robot_ids)
}

/// At start, with `adaptive.reallocation.enabled`: the hysteresis it applies.
pub fn reallocation_line(cfg: &ReallocationConfig) -> String {
    format!(
        "adaptive re-allocation on: a robot silent for {} s is lost, one heard for {} s is back, at most one change per {} s",
        cfg.lost_after_s, cfg.rejoin_after_s, cfg.min_interval_s
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> crate::plan::Plan {
        let (config, _, _) = crate::test_support::paper(3, 0);
        crate::plan::Selection::new(config, "clustered-heterogeneous", Some(3), 0).unwrap().prepare().unwrap()
    }

    #[test]
    fn a_version_names_its_members_and_a_region_its_robots() {
        let p = plan();
        let mut l1 = p.layer1();
        l1.version = 2;
        l1.region_of_robot[3] = UNASSIGNED;
        let line = version_line(&l1, "re-allocation");
        assert_eq!(line, "re-allocation: plan version 2 with ℓ = 3 for robots [1, 2, 3, 5, 6]");
        let m = crate::assignment::assignment_messages(&p.layer1(), Default::default()).remove(0);
        let full = region_line(&m);
        assert!(full.starts_with(&format!("region 1/3: robots {:?}, area ", m.robot_ids)), "{full}");
        assert!(full.ends_with(&format!("ε(M-ACO) = {:.4}", m.maco_efficiency)), "{full}");
        assert_eq!(region_brief(&m), format!("  region 1/3: robots {:?}", m.robot_ids));
    }

    #[test]
    fn the_reallocation_line_gives_its_three_times() {
        let cfg =
            ReallocationConfig { lost_after_s: 2.5, rejoin_after_s: 4.0, min_interval_s: 1.5, ..Default::default() };
        assert_eq!(
            reallocation_line(&cfg),
            "adaptive re-allocation on: a robot silent for 2.5 s is lost, one heard for 4 s is back, at most one change per 1.5 s"
        );
    }
}
