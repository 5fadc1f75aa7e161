//! What rosbag2's MCAP storage writes about a topic, as Jazzy writes it: the `ros2msg` schema
//! text (the type's `.msg` with every dependent definition appended, as rosbag2's
//! `LocalMessageDefinitionSource` builds it from the installed `.msg` files), the offered QoS
//! profiles in their version-9 YAML form (`offered_qos_profiles`) and the REP-2011 type hash
//! (`topic_type_hash`).

use coverage_msgs::type_hash::{type_hash, DEFINITIONS};
use ros2_client::qos::{Durability, History, Liveliness, Reliability};
use ros2_client::QosProfile;
use std::collections::BTreeSet;
use std::time::Duration;

/// Why a schema could not be built.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum SchemaError {
    #[error("no .msg definition of {0} (coverage_msgs::type_hash::DEFINITIONS)")]
    Unknown(String),
    #[error("{0}: dependencies nest deeper than {MAX_DEPTH} levels")]
    TooDeep(String),
    #[error("type hash of {0}: {1}")]
    Hash(String, String),
}

/// rosbag2's recursion limit for dependent definitions.
const MAX_DEPTH: usize = 50;

/// The line rosbag2 puts before every dependent definition (80 `=`).
pub const SEPARATOR: &str = "================================================================================";

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "string",
];

/// The `.msg` text of `pkg/msg/Type` or `pkg/Type`.
fn msg_text(type_name: &str) -> Option<&'static str> {
    let full = match type_name.split('/').collect::<Vec<_>>()[..] {
        [p, "msg", t] => format!("{p}/msg/{t}"),
        [p, t] => format!("{p}/msg/{t}"),
        _ => return None,
    };
    DEFINITIONS.iter().find(|(n, _)| *n == full).map(|(_, t)| *t)
}

/// The field types a definition refers to, as rosbag2 finds them: the first word of every line
/// (array brackets stripped) that is followed by whitespace and is not a primitive, prefixed with
/// `package` when it has no package of its own; sorted, each once.
pub fn dependencies(text: &str, package: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in text.lines() {
        let line = line.trim_start();
        let end = line.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '/')).unwrap_or(line.len());
        let (ty, mut rest) = line.split_at(end);
        if ty.is_empty() {
            continue;
        }
        if let Some(r) = rest.strip_prefix('[') {
            match r.find(']') {
                Some(i) => rest = &r[i + 1..],
                None => continue,
            }
        }
        if !rest.starts_with([' ', '\t', '\r']) || PRIMITIVES.contains(&ty) {
            continue;
        }
        out.insert(if ty.contains('/') { ty.to_owned() } else { format!("{package}/{ty}") });
    }
    out
}

/// The complete `ros2msg` definition of `type_name` (`pkg/msg/Type`): its `.msg` text, then for
/// every dependency not written yet, depth first in sorted order, a newline, [`SEPARATOR`],
/// `MSG: pkg/Type` and that type's text (rosbag2's `get_full_text`).
pub fn ros2msg_definition(type_name: &str) -> Result<String, SchemaError> {
    fn append(name: &str, depth: usize, seen: &mut BTreeSet<String>, root: &str) -> Result<String, SchemaError> {
        if depth == 0 {
            return Err(SchemaError::TooDeep(root.to_owned()));
        }
        let text = msg_text(name).ok_or_else(|| SchemaError::Unknown(name.to_owned()))?;
        let package = name.split('/').next().unwrap_or_default();
        let mut out = text.to_owned();
        for dep in dependencies(text, package) {
            if seen.insert(dep.clone()) {
                out.push('\n');
                out.push_str(SEPARATOR);
                out.push_str("\nMSG: ");
                out.push_str(&dep);
                out.push('\n');
                out.push_str(&append(&dep, depth - 1, seen, root)?);
            }
        }
        Ok(out)
    }
    append(type_name, MAX_DEPTH, &mut BTreeSet::new(), type_name)
}

/// `RIHS01_…` of a type, for the channel's `topic_type_hash`.
pub fn topic_type_hash(type_name: &str) -> Result<String, SchemaError> {
    type_hash(type_name).map_err(|e| SchemaError::Hash(type_name.to_owned(), e.to_string()))
}

/// rmw's `RMW_DURATION_INFINITE` as rosbag2 writes it (`sec`, `nsec`).
const INFINITE: (u64, u64) = (9_223_372_036, 854_775_807);

fn duration_yaml(d: Option<Duration>, indent: &str, key: &str, out: &mut String) {
    let (sec, nsec) = d.map_or(INFINITE, |d| (d.as_secs(), u64::from(d.subsec_nanos())));
    out.push_str(&format!("{indent}{key}:\n{indent}  sec: {sec}\n{indent}  nsec: {nsec}\n"));
}

/// One offered QoS profile as a YAML mapping (rosbag2's version-9 form: policy names as rmw's
/// strings, durations as `sec`/`nsec`, unset durations infinite), each line prefixed `indent`,
/// the first with `first` instead (`"- "` in a list).
fn qos_yaml(q: &QosProfile, first: &str, indent: &str, out: &mut String) {
    let (history, depth) = match q.history {
        History::KeepLast { depth } => ("keep_last", depth),
        History::KeepAll => ("keep_all", 0),
    };
    let reliability = match q.reliability {
        Reliability::BestEffort => "best_effort",
        Reliability::Reliable { .. } => "reliable",
    };
    let durability = match q.durability {
        Durability::Volatile => "volatile",
        Durability::TransientLocal => "transient_local",
    };
    let liveliness = match q.liveliness {
        Liveliness::Automatic => "automatic",
        Liveliness::ManualByTopic => "manual_by_topic",
    };
    out.push_str(&format!("{first}history: {history}\n"));
    out.push_str(&format!("{indent}depth: {depth}\n{indent}reliability: {reliability}\n"));
    out.push_str(&format!("{indent}durability: {durability}\n"));
    duration_yaml(q.deadline, indent, "deadline", out);
    duration_yaml(q.lifespan, indent, "lifespan", out);
    out.push_str(&format!("{indent}liveliness: {liveliness}\n"));
    duration_yaml(q.liveliness_lease, indent, "liveliness_lease_duration", out);
    out.push_str(&format!("{indent}avoid_ros_namespace_conventions: false\n"));
}

/// The offered QoS profiles of a topic's writers as a YAML list indented by `indent` (the form
/// of `metadata.yaml`, version 9).
pub fn qos_list_yaml(profiles: &[QosProfile], indent: &str) -> String {
    let mut out = String::new();
    let inner = format!("{indent}  ");
    for q in profiles {
        qos_yaml(q, &format!("{indent}- "), &inner, &mut out);
    }
    out
}

/// The channel metadata `offered_qos_profiles`: the same list as a YAML document (rosbag2's
/// `serialize_rclcpp_qos_vector`, which has no final newline).
pub fn offered_qos_profiles(profiles: &[QosProfile]) -> String {
    let mut s = qos_list_yaml(profiles, "");
    s.truncate(s.trim_end().len());
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dependencies_are_found_as_rosbag2_finds_them() {
        let text = "# a comment with Words in it\nstd_msgs/Header header\n  Pose[] poses # x\nuint8 A=1\n\
                    float64[3] v\nstring<=8 s\nPoint[<=4] p\n\nbuiltin_interfaces/Time t\n";
        let d: Vec<String> = dependencies(text, "geometry_msgs").into_iter().collect();
        assert_eq!(d, ["builtin_interfaces/Time", "geometry_msgs/Point", "geometry_msgs/Pose", "std_msgs/Header"]);
    }

    #[test]
    fn a_full_definition_appends_each_dependency_once_depth_first() {
        let s = ros2msg_definition("geometry_msgs/msg/PoseStamped").unwrap();
        let blocks: Vec<&str> =
            s.split(&format!("\n{SEPARATOR}\n")).map(|b| b.lines().next().unwrap_or_default()).collect();
        // The top-level text first (no header), then Pose, its Point and Quaternion, then Header
        // and its Time: sorted at each level, depth first.
        assert!(s.starts_with(msg_text("geometry_msgs/msg/PoseStamped").unwrap()));
        assert_eq!(
            blocks[1..],
            [
                "MSG: geometry_msgs/Pose",
                "MSG: geometry_msgs/Point",
                "MSG: geometry_msgs/Quaternion",
                "MSG: std_msgs/Header",
                "MSG: builtin_interfaces/Time"
            ]
        );
        // A type used twice (PoseArray: Header, Pose[]) is written once.
        let a = ros2msg_definition("geometry_msgs/msg/PoseArray").unwrap();
        assert_eq!(a.matches("MSG: geometry_msgs/Point\n").count(), 1);
        assert!(matches!(ros2msg_definition("no_pkg/msg/Nothing"), Err(SchemaError::Unknown(_))));
    }

    #[test]
    fn every_recorded_type_has_a_definition_and_a_hash() {
        for t in super::super::RECORDED_TYPES {
            let d = ros2msg_definition(t).unwrap_or_else(|e| panic!("{t}: {e}"));
            assert!(!d.is_empty());
            assert!(topic_type_hash(t).unwrap().starts_with("RIHS01_"));
        }
    }

    #[test]
    fn qos_profiles_have_rosbag2s_version_9_form() {
        let q = crate::qos::stream();
        assert_eq!(
            offered_qos_profiles(&[q]),
            "- history: keep_last\n  depth: 16\n  reliability: reliable\n  durability: volatile\n  deadline:\n    \
             sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  \
             liveliness: automatic\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  \
             avoid_ros_namespace_conventions: false"
        );
        let l = crate::qos::latched(3).deadline(Some(Duration::from_millis(1500)));
        let y = qos_list_yaml(&[l], "    ");
        assert!(y.starts_with("    - history: keep_last\n      depth: 3\n"), "{y}");
        assert!(y.contains("      durability: transient_local\n"), "{y}");
        assert!(y.contains("      deadline:\n        sec: 1\n        nsec: 500000000\n"), "{y}");
    }
}
