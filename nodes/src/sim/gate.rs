//! Commands only from their controller: which node each DDS writer belongs to (from the
//! `ros_discovery_info` every ROS 2 participant publishes), and the gate that lets a robot's
//! `/robot_N/cmd_vel` through only from the writer of node `/robot_N/coverage_controller`.
//!
//! A command from a writer that no participant has announced yet is held (the latest one per
//! robot) until the announcement arrives: a controller's writer and its participant's
//! `ros_discovery_info` are two DDS writers, so their first samples can arrive in either order.
//! A participant may only claim writers of its own (their GUID prefix is the participant's).
//! Identity is by node name: a participant that names one of its nodes like a controller is not
//! told apart without DDS Security (docs/ros2.md, threat model).

use coverage_msgs::geometry_msgs::TwistStamped;
pub use coverage_msgs::rmw_dds_common::{
    Gid, NodeEntitiesInfo as NodeInfo, ParticipantEntitiesInfo as ParticipantInfo,
};
use std::collections::{BTreeMap, HashMap};

/// Nodes one participant may announce before the announcement is refused.
pub const MAX_NODES_PER_PARTICIPANT: usize = 4096;
/// Writers one node may announce before the announcement is refused.
pub const MAX_WRITERS_PER_NODE: usize = 65_536;

/// Announcements one participant may make in a burst before the gate reads them (one per
/// entity it creates: a node announces itself again for every reader, writer and service).
pub const ANNOUNCEMENTS_PER_PARTICIPANT: usize = 64;

/// Depth of the gate's `ros_discovery_info` reader in a graph of about `participants`
/// participants (at least 16). RustDDS keeps one sample cache per topic in a participant, shared
/// by every reader of the topic (ros2-client's own graph reader too) and bounded by the largest
/// reader depth, across all writers of this keyless topic. A participant's last announcement
/// must outlive every other participant's start-up burst until the gate drains the reader:
/// evicted, it never comes again, and that robot's commands are held for good.
pub fn discovery_info_depth(participants: usize) -> usize {
    ANNOUNCEMENTS_PER_PARTICIPANT * participants.max(16)
}

/// Why an announcement was not taken.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InfoRefused {
    #[error("participant {participant} announces {nodes} nodes (at most {MAX_NODES_PER_PARTICIPANT})")]
    TooManyNodes { participant: Gid, nodes: usize },
    #[error("node {node} announces {writers} writers (at most {MAX_WRITERS_PER_NODE})")]
    TooManyWriters { node: String, writers: usize },
}

/// Writer GID → the fully qualified name of the node that announced it.
#[derive(Debug, Default)]
pub struct NodeWriters {
    /// Participant prefix → the writers it announced (to replace them on its next announcement).
    by_participant: BTreeMap<[u8; 12], Vec<Gid>>,
    owner: HashMap<Gid, String>,
    /// Node name → the participant that announced it last (to tell an operator when it moves).
    node_home: HashMap<String, [u8; 12]>,
}

impl NodeWriters {
    /// Takes a participant's announcement (it replaces that participant's previous one).
    /// Returns the node names that moved from another participant (a restart, or a second node
    /// of that name), for the caller to report.
    pub fn update(&mut self, info: &ParticipantInfo) -> Result<Vec<String>, InfoRefused> {
        log::debug!(
            "ros_discovery_info from {}: {:?}",
            info.gid,
            info.node_entities_info_seq
                .iter()
                .map(|n| (n.fully_qualified_name(), n.writer_gid_seq.len()))
                .collect::<Vec<_>>()
        );
        let p = info.gid.prefix();
        if info.node_entities_info_seq.len() > MAX_NODES_PER_PARTICIPANT {
            return Err(InfoRefused::TooManyNodes { participant: info.gid, nodes: info.node_entities_info_seq.len() });
        }
        if let Some(n) = info.node_entities_info_seq.iter().find(|n| n.writer_gid_seq.len() > MAX_WRITERS_PER_NODE) {
            return Err(InfoRefused::TooManyWriters {
                node: n.fully_qualified_name(),
                writers: n.writer_gid_seq.len(),
            });
        }
        for g in self.by_participant.remove(&p).unwrap_or_default() {
            self.owner.remove(&g);
        }
        let mut mine = Vec::new();
        let mut moved = Vec::new();
        for n in &info.node_entities_info_seq {
            let name = n.fully_qualified_name();
            // A participant can only speak for its own writers.
            for g in n.writer_gid_seq.iter().filter(|g| g.prefix() == p) {
                self.owner.insert(*g, name.clone());
                mine.push(*g);
            }
            if self.node_home.insert(name.clone(), p).is_some_and(|old| old != p) {
                moved.push(name);
            }
        }
        self.by_participant.insert(p, mine);
        Ok(moved)
    }

    /// The node that announced writer `w`, if any did.
    pub fn owner(&self, w: &Gid) -> Option<&str> {
        self.owner.get(w).map(String::as_str)
    }
}

/// What the gate did with a command.
#[derive(Debug, PartialEq)]
pub enum Gated {
    /// From the robot's controller: pass it to the simulator.
    Pass(usize, TwistStamped),
    /// From another node's writer: drop, naming it.
    Foreign { robot: usize, writer: Gid, node: String },
    /// Held until its writer is announced; a command held before from an unannounced writer
    /// was displaced (dropped), named here.
    Displaced { robot: usize, writer: Gid },
}

/// The per-robot gate.
#[derive(Debug)]
pub struct CmdGate {
    /// Robot i's controller node, `/robot_{i+1}/coverage_controller`.
    expected: Vec<String>,
    /// Off: every writer passes (`cmd_from_controller_only:=false`).
    enforce: bool,
    held: Vec<Option<(Gid, TwistStamped)>>,
    pub foreign: u64,
    pub displaced: u64,
}

impl CmdGate {
    pub fn new(expected: Vec<String>, enforce: bool) -> CmdGate {
        let n = expected.len();
        CmdGate { expected, enforce, held: vec![None; n], foreign: 0, displaced: 0 }
    }

    /// Robot `i`'s command from writer `w`.
    pub fn on_cmd(&mut self, i: usize, w: Gid, m: TwistStamped, writers: &NodeWriters) -> Vec<Gated> {
        if !self.enforce {
            return vec![Gated::Pass(i, m)];
        }
        match writers.owner(&w) {
            Some(node) if node == self.expected[i] => vec![Gated::Pass(i, m)],
            Some(node) => {
                self.foreign += 1;
                vec![Gated::Foreign { robot: i, writer: w, node: node.to_owned() }]
            }
            // A newer command from the same writer replaces its held one, as the simulator keeps
            // only a robot's newest command (a controller answering a re-sent step before its
            // announcement arrived); one from another unannounced writer displaces it.
            None => match self.held[i].replace((w, m)) {
                Some((old, _)) if old != w => {
                    self.displaced += 1;
                    vec![Gated::Displaced { robot: i, writer: old }]
                }
                _ => Vec::new(),
            },
        }
    }

    /// After an announcement: held commands whose writer is now known pass or are dropped.
    pub fn release(&mut self, writers: &NodeWriters) -> Vec<Gated> {
        let mut out = Vec::new();
        for i in 0..self.held.len() {
            let Some((w, _)) = &self.held[i] else { continue };
            if writers.owner(w).is_none() {
                continue;
            }
            let (w, m) = self.held[i].take().expect("checked above");
            out.extend(self.on_cmd(i, w, m, writers));
        }
        out
    }

    /// Robots with a command held from an unannounced writer.
    pub fn holding(&self) -> Vec<usize> {
        (0..self.held.len()).filter(|&i| self.held[i].is_some()).map(|i| i + 1).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gid(participant: u8, entity: u8) -> Gid {
        let mut b = [0u8; 16];
        b[..12].fill(participant);
        b[15] = entity;
        Gid::new(b)
    }

    fn info(participant: u8, nodes: &[(&str, &str, &[u8])]) -> ParticipantInfo {
        ParticipantInfo {
            gid: gid(participant, 0xc1),
            node_entities_info_seq: nodes
                .iter()
                .map(|(ns, name, ws)| NodeInfo {
                    node_namespace: ns.to_string(),
                    node_name: name.to_string(),
                    reader_gid_seq: vec![],
                    writer_gid_seq: ws.iter().map(|&e| gid(participant, e)).collect(),
                })
                .collect(),
        }
    }

    fn cmd() -> TwistStamped {
        TwistStamped::default()
    }

    fn gate() -> CmdGate {
        CmdGate::new(vec!["/robot_1/coverage_controller".into(), "/robot_2/coverage_controller".into()], true)
    }

    #[test]
    fn only_the_robots_own_controller_passes() {
        let mut w = NodeWriters::default();
        w.update(&info(1, &[("/robot_1", "coverage_controller", &[7])])).unwrap();
        w.update(&info(2, &[("/", "teleop", &[7])])).unwrap();
        let mut g = gate();
        assert_eq!(g.on_cmd(0, gid(1, 7), cmd(), &w), vec![Gated::Pass(0, cmd())]);
        // Robot 2's topic written by robot 1's controller: foreign.
        assert!(
            matches!(&g.on_cmd(1, gid(1, 7), cmd(), &w)[..], [Gated::Foreign { node, .. }] if node == "/robot_1/coverage_controller")
        );
        assert!(matches!(&g.on_cmd(0, gid(2, 7), cmd(), &w)[..], [Gated::Foreign { node, .. }] if node == "/teleop"));
        assert_eq!(g.foreign, 2);
    }

    #[test]
    fn an_unannounced_writer_is_held_until_its_participant_speaks() {
        let mut w = NodeWriters::default();
        let mut g = gate();
        assert!(g.on_cmd(0, gid(1, 7), cmd(), &w).is_empty());
        assert_eq!(g.holding(), vec![1]);
        // A newer one from the same writer replaces it; one from another writer displaces it
        // (bounded: one per robot).
        assert!(g.on_cmd(0, gid(1, 7), cmd(), &w).is_empty());
        assert_eq!(g.displaced, 0);
        assert!(matches!(&g.on_cmd(0, gid(3, 7), cmd(), &w)[..], [Gated::Displaced { robot: 0, .. }]));
        assert_eq!(g.displaced, 1);
        assert!(
            matches!(&g.on_cmd(0, gid(1, 7), cmd(), &w)[..], [Gated::Displaced { writer, .. }] if *writer == gid(3, 7))
        );
        assert_eq!(g.displaced, 2);
        w.update(&info(1, &[("/robot_1", "coverage_controller", &[7])])).unwrap();
        assert_eq!(g.release(&w), vec![Gated::Pass(0, cmd())]);
        assert!(g.holding().is_empty());
        // A plain DDS participant never announces: held, never passed.
        assert!(g.on_cmd(1, gid(9, 1), cmd(), &w).is_empty());
        assert!(g.release(&w).is_empty());
        assert_eq!(g.holding(), vec![2]);
    }

    #[test]
    fn a_participant_cannot_claim_another_participants_writer() {
        let mut w = NodeWriters::default();
        w.update(&info(1, &[("/robot_1", "coverage_controller", &[7])])).unwrap();
        // Participant 2 claims participant 1's writer under its own node name.
        let mut rogue = info(2, &[("/", "rogue", &[])]);
        rogue.node_entities_info_seq[0].writer_gid_seq.push(gid(1, 7));
        w.update(&rogue).unwrap();
        assert_eq!(w.owner(&gid(1, 7)), Some("/robot_1/coverage_controller"));
    }

    #[test]
    fn a_new_announcement_replaces_the_old_and_a_move_is_reported() {
        let mut w = NodeWriters::default();
        w.update(&info(1, &[("/robot_1", "coverage_controller", &[7])])).unwrap();
        w.update(&info(1, &[])).unwrap();
        assert_eq!(w.owner(&gid(1, 7)), None, "the participant no longer has that node");
        // A restarted controller: a new participant with the same node name.
        let moved = w.update(&info(3, &[("/robot_1", "coverage_controller", &[8])])).unwrap();
        assert_eq!(moved, vec!["/robot_1/coverage_controller".to_string()]);
        assert_eq!(w.owner(&gid(3, 8)), Some("/robot_1/coverage_controller"));
    }

    #[test]
    fn oversized_announcements_are_refused() {
        let mut w = NodeWriters::default();
        let mut big = info(1, &[]);
        big.node_entities_info_seq =
            vec![info(1, &[("/", "x", &[])]).node_entities_info_seq[0].clone(); MAX_NODES_PER_PARTICIPANT + 1];
        assert!(matches!(w.update(&big), Err(InfoRefused::TooManyNodes { .. })));
    }

    #[test]
    fn the_gate_can_be_opened() {
        let w = NodeWriters::default();
        let mut g = CmdGate::new(vec!["/robot_1/coverage_controller".into()], false);
        assert_eq!(g.on_cmd(0, gid(9, 9), cmd(), &w), vec![Gated::Pass(0, cmd())]);
    }
}
