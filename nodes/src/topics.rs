//! The topic graph: every topic's name, message type, QoS, publisher and subscribers, in one
//! table ([`TOPICS`]). Nodes take their names from the functions and constants here and their
//! QoS from [`TopicSpec::qos`]; the user documentation's topic table is checked against
//! [`markdown_table`] by a test.
//!
//! Names with `N` are per robot (1-based), with `J` per region (1-based).

use crate::qos;
use ros2_client::QosProfile;

pub const CLOCK: &str = "/clock";
pub const POSES: &str = "/swarm/poses";
pub const ASSIGNMENTS: &str = "/swarm/region_assignments";
pub const MARKERS: &str = "/swarm/markers";
/// The targeted grids, replaced at run time (a `nav_msgs/msg/OccupancyGrid` on the field's grid).
pub const TARGETS: &str = "/swarm/targets";
pub const DIAGNOSTICS: &str = "/diagnostics";
/// The DDS topic (no `rt/` prefix) where every ROS 2 participant announces its nodes and their
/// readers and writers (`rmw_dds_common/msg/ParticipantEntitiesInfo`).
pub const ROS_DISCOVERY_INFO: &str = "ros_discovery_info";

/// Node names (namespace, name): the nodes' defaults, the launch specs' and the security
/// enclaves' (`--ros-args -r __ns:=… -r __node:=…` override them).
pub const TASK_ALLOCATOR_NODE: (&str, &str) = ("/", "task_allocator");
pub const SWARM_SIM_NODE: (&str, &str) = ("/", "swarm_sim");
pub const SWARM_VIZ_NODE: (&str, &str) = ("/", "swarm_viz");
pub const CRAZYFLIE_BRIDGE_NODE: (&str, &str) = ("/", "crazyflie_bridge");

/// Crazyswarm2's transforms (`crazyflie_sim` publishes every robot's pose here).
pub const TF: &str = "/tf";
/// The topic-table entries of a Crazyflie's own topics (`cfK` is its name in `crazyflies.yaml`).
pub const CF_CMD_FULL_STATE: &str = "/cfK/cmd_full_state";
pub const CF_POSE: &str = "/cfK/pose";
pub const CF_STATUS: &str = "/cfK/status";

/// `/NAME/cmd_full_state` of the Crazyflie `NAME`.
pub fn cf_cmd_full_state(name: &str) -> String {
    format!("/{name}/cmd_full_state")
}
/// `/NAME/pose` of the Crazyflie `NAME` (the hardware server's pose).
pub fn cf_pose(name: &str) -> String {
    format!("/{name}/pose")
}
/// `/NAME/status` of the Crazyflie `NAME` (the hardware server's battery and link status).
pub fn cf_status(name: &str) -> String {
    format!("/{name}/status")
}
/// `/NAME/notify_setpoints_stop` (service) of the Crazyflie `NAME`.
pub fn cf_notify_setpoints_stop(name: &str) -> String {
    format!("/{name}/notify_setpoints_stop")
}
/// Crazyswarm2's emergency stop of every robot (service `std_srvs/srv/Empty`).
pub const CF_ALL_EMERGENCY: &str = "/all/emergency";

/// Robot N's controller: `/robot_N` `coverage_controller`.
pub fn controller_node_name(robot: usize) -> (String, String) {
    (format!("/robot_{robot}"), "coverage_controller".to_owned())
}

/// Region J's density server: `/region_J` `density_server`.
pub fn density_server_node(region: usize) -> (String, String) {
    (format!("/region_{region}"), "density_server".to_owned())
}

/// A static (namespace, name) as owned strings.
pub fn node_name((ns, name): (&str, &str)) -> (String, String) {
    (ns.to_owned(), name.to_owned())
}

/// `/ns/name` as ROS prints it.
pub fn fully_qualified((ns, name): (&str, &str)) -> String {
    format!("{}/{name}", ns.trim_end_matches('/'))
}

/// The node that commands robot N: `/robot_N/coverage_controller`.
pub fn controller_node(robot: usize) -> String {
    let (ns, name) = controller_node_name(robot);
    fully_qualified((&ns, &name))
}

/// `/robot_N/pose`.
pub fn pose(robot: usize) -> String {
    format!("/robot_{robot}/pose")
}
/// `/robot_N/cmd_vel`.
pub fn cmd_vel(robot: usize) -> String {
    format!("/robot_{robot}/cmd_vel")
}
/// `/robot_N/battery_state`.
pub fn battery_state(robot: usize) -> String {
    format!("/robot_{robot}/battery_state")
}
/// `/robot_N/density_patch`.
pub fn density_patch(robot: usize) -> String {
    format!("/robot_{robot}/density_patch")
}
/// `/robot_N/controller_status`.
pub fn controller_status(robot: usize) -> String {
    format!("/robot_{robot}/controller_status")
}
/// `/region_J/status`.
pub fn region_status(region: usize) -> String {
    format!("/region_{region}/status")
}
/// `/region_J/density_grid`.
pub fn density_grid(region: usize) -> String {
    format!("/region_{region}/density_grid")
}

/// The QoS classes of the graph (see [`crate::qos`] for why each is what it is).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QosClass {
    /// Reliable, volatile, keep-last [`qos::STREAM_DEPTH`]: the per-step streams.
    Stream,
    /// Reliable, transient-local, keep-last one sample per region: the assignments.
    LatchedPerRegion,
    /// Reliable, transient-local, keep-last 1: the density grids (RViz's Map default).
    LatchedLast,
    /// Reliable, volatile, keep-last 1: displays republished at a few Hz.
    Display,
    /// Reliable, volatile, keep-last 1: the reader of commands from outside the project.
    Command,
    /// Best effort, volatile, keep-last [`qos::STREAM_DEPTH`]: a reader of a high-rate pose
    /// stream from outside the project (a lost sample is superseded by the next one).
    Sensor,
}

impl QosClass {
    /// The profile; `regions` is ℓ (the depth of [`QosClass::LatchedPerRegion`]).
    pub fn profile(self, regions: usize) -> QosProfile {
        match self {
            QosClass::Stream => qos::stream(),
            QosClass::LatchedPerRegion => qos::latched(regions),
            QosClass::LatchedLast => qos::latched(1),
            QosClass::Display => qos::display(),
            QosClass::Command => qos::command(),
            QosClass::Sensor => qos::sampled(qos::STREAM_DEPTH),
        }
    }

    /// The profile's name in the documentation ([`crate::qos`]'s functions).
    pub fn describe(self) -> &'static str {
        match self {
            QosClass::Stream => "stream",
            QosClass::LatchedPerRegion => "latched(ℓ)",
            QosClass::LatchedLast => "latched(1)",
            QosClass::Display => "display",
            QosClass::Command => "command (reader)",
            QosClass::Sensor => "sampled (reader)",
        }
    }
}

/// One topic of the graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TopicSpec {
    /// The name, with `N` / `J` for the robot / region number.
    pub name: &'static str,
    /// The ROS type name (`pkg/msg/Type`).
    pub type_name: &'static str,
    pub qos: QosClass,
    pub publisher: &'static str,
    pub subscribers: &'static str,
}

/// Every topic the nodes publish or subscribe, publisher order.
pub const TOPICS: &[TopicSpec] = &[
    TopicSpec {
        name: "/swarm/region_assignments",
        type_name: "coverage_swarm_msgs/msg/RegionAssignment",
        qos: QosClass::LatchedPerRegion,
        publisher: "task_allocator",
        subscribers: "density_server, coverage_controller, swarm_sim, swarm_viz",
    },
    TopicSpec {
        name: "/swarm/poses",
        type_name: "geometry_msgs/msg/PoseArray",
        qos: QosClass::Stream,
        publisher: "swarm_sim, crazyflie_bridge",
        subscribers: "density_server, coverage_controller, swarm_viz, task_allocator",
    },
    TopicSpec {
        name: "/robot_N/pose",
        type_name: "geometry_msgs/msg/PoseStamped",
        qos: QosClass::Stream,
        publisher: "swarm_sim, crazyflie_bridge",
        subscribers: "coverage_controller",
    },
    TopicSpec {
        name: "/robot_N/battery_state",
        type_name: "sensor_msgs/msg/BatteryState",
        qos: QosClass::Stream,
        publisher: "swarm_sim (with `adaptive.battery`), crazyflie_bridge (with `--battery-status`)",
        subscribers: "coverage_controller (with `--pose-source swarm\\|topic`; acts on it when the plan has batteries), external tools",
    },
    TopicSpec {
        name: "/clock",
        type_name: "rosgraph_msgs/msg/Clock",
        qos: QosClass::Stream,
        publisher: "swarm_sim",
        subscribers: "task_allocator",
    },
    TopicSpec {
        name: "/diagnostics",
        type_name: "diagnostic_msgs/msg/DiagnosticArray",
        qos: QosClass::Stream,
        publisher: "swarm_sim, crazyflie_bridge",
        subscribers: "external tools",
    },
    TopicSpec {
        name: "/swarm/operator_state",
        type_name: "diagnostic_msgs/msg/DiagnosticArray",
        qos: QosClass::LatchedLast,
        publisher: "swarm_sim, crazyflie_bridge",
        subscribers: "task_allocator (with `adaptive.reallocation`), operator, external tools",
    },
    TopicSpec {
        name: "/robot_N/density_patch",
        type_name: "coverage_swarm_msgs/msg/DensityPatch",
        qos: QosClass::Stream,
        publisher: "density_server",
        subscribers: "coverage_controller",
    },
    TopicSpec {
        name: "/region_J/status",
        type_name: "coverage_swarm_msgs/msg/RegionStatus",
        qos: QosClass::Stream,
        publisher: "density_server",
        subscribers: "swarm_sim, crazyflie_bridge",
    },
    TopicSpec {
        name: "/region_J/density_grid",
        type_name: "nav_msgs/msg/OccupancyGrid",
        qos: QosClass::LatchedLast,
        publisher: "density_server",
        subscribers: "RViz",
    },
    TopicSpec {
        name: "/robot_N/cmd_vel",
        type_name: "geometry_msgs/msg/TwistStamped",
        qos: QosClass::Stream,
        publisher: "coverage_controller",
        subscribers: "swarm_sim, crazyflie_bridge",
    },
    TopicSpec {
        name: "/robot_N/controller_status",
        type_name: "coverage_swarm_msgs/msg/ControllerStatus",
        qos: QosClass::Stream,
        publisher: "coverage_controller",
        subscribers: "swarm_sim, crazyflie_bridge, task_allocator",
    },
    TopicSpec {
        name: "/swarm/markers",
        type_name: "visualization_msgs/msg/MarkerArray",
        qos: QosClass::Display,
        publisher: "swarm_viz",
        subscribers: "RViz",
    },
    TopicSpec {
        name: "/swarm/targets",
        type_name: "nav_msgs/msg/OccupancyGrid",
        qos: QosClass::Command,
        publisher: "operator",
        subscribers: "task_allocator",
    },
    TopicSpec {
        name: "/cfK/cmd_full_state",
        type_name: "crazyflie_interfaces/msg/FullState",
        qos: QosClass::Stream,
        publisher: "crazyflie_bridge",
        subscribers: "Crazyswarm2's crazyflie_server",
    },
    TopicSpec {
        name: "/tf",
        type_name: "tf2_msgs/msg/TFMessage",
        qos: QosClass::Sensor,
        publisher: "Crazyswarm2's crazyflie_server (simulation)",
        subscribers: "crazyflie_bridge (`--pose-source tf`)",
    },
    TopicSpec {
        name: "/cfK/pose",
        type_name: "geometry_msgs/msg/PoseStamped",
        qos: QosClass::Sensor,
        publisher: "Crazyswarm2's crazyflie_server (hardware)",
        subscribers: "crazyflie_bridge (`--pose-source pose`)",
    },
    TopicSpec {
        name: "/cfK/status",
        type_name: "crazyflie_interfaces/msg/Status",
        qos: QosClass::Sensor,
        publisher: "Crazyswarm2's crazyflie_server (hardware)",
        subscribers: "crazyflie_bridge (`--battery-status`)",
    },
];

/// One service of the graph (DDS topics `rq/<name>Request` and `rr/<name>Reply`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ServiceSpec {
    /// The name, with `N` for the robot number.
    pub name: &'static str,
    /// The ROS type name (`pkg/srv/Type`).
    pub type_name: &'static str,
    pub server: &'static str,
    /// Who may call it (under DDS Security: the only enclaves that may publish its requests).
    pub clients: &'static str,
}

/// Every service the nodes serve besides each node's parameter services: the operator's
/// commands ([`crate::operator`]).
pub const SERVICES: &[ServiceSpec] = &[
    ServiceSpec {
        name: crate::operator::EMERGENCY_STOP,
        type_name: "std_srvs/srv/Trigger",
        server: "swarm_sim, crazyflie_bridge",
        clients: "operator",
    },
    ServiceSpec {
        name: crate::operator::LAND,
        type_name: "std_srvs/srv/Trigger",
        server: "swarm_sim, crazyflie_bridge",
        clients: "operator",
    },
    ServiceSpec {
        name: crate::operator::PAUSE,
        type_name: "std_srvs/srv/SetBool",
        server: "swarm_sim, crazyflie_bridge",
        clients: "operator",
    },
    ServiceSpec {
        name: crate::operator::GO_HOME,
        type_name: "std_srvs/srv/Trigger",
        server: "swarm_sim, crazyflie_bridge",
        clients: "operator",
    },
];

/// The service table as the documentation shows it (one markdown row per service).
pub fn services_markdown_table() -> String {
    let mut s = String::from("| service | type | server | clients |\n|---|---|---|---|\n");
    for t in SERVICES {
        s.push_str(&format!("| `{}` | `{}` | {} | {} |\n", t.name, t.type_name, t.server, t.clients));
    }
    s
}

/// The entry of a topic name (`/robot_3/pose` finds `/robot_N/pose`).
pub fn spec_of(topic: &str) -> Option<&'static TopicSpec> {
    let generic = generic_name(topic);
    TOPICS.iter().find(|t| t.name == generic)
}

/// `/robot_3/pose` → `/robot_N/pose`, `/region_2/status` → `/region_J/status`.
pub fn generic_name(topic: &str) -> String {
    topic
        .split('/')
        .map(|part| {
            let numbered = |prefix: &str, letter: &str| {
                part.strip_prefix(prefix)
                    .filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
                    .map(|_| format!("{prefix}{letter}"))
            };
            numbered("robot_", "N").or_else(|| numbered("region_", "J")).unwrap_or_else(|| part.to_owned())
        })
        .collect::<Vec<_>>()
        .join("/")
}

/// The QoS of a topic of the table; `regions` is ℓ. Panics on a name not in the table (a
/// programming error caught by the nodes' tests).
pub fn qos_of(topic: &str, regions: usize) -> QosProfile {
    spec_of(topic).unwrap_or_else(|| panic!("{topic} is not in the topic table")).qos.profile(regions)
}

/// The table as the documentation shows it (one markdown row per topic).
pub fn markdown_table() -> String {
    let mut s = String::from("| topic | type | QoS | publisher | subscribers |\n|---|---|---|---|---|\n");
    for t in TOPICS {
        s.push_str(&format!(
            "| `{}` | `{}` | {} | {} | {} |\n",
            t.name,
            t.type_name,
            t.qos.describe(),
            t.publisher,
            t.subscribers
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use coverage_msgs::coverage_swarm_msgs::{ControllerStatus, DensityPatch, RegionAssignment, RegionStatus};
    use coverage_msgs::crazyflie_interfaces::FullState;
    use coverage_msgs::diagnostic_msgs::DiagnosticArray;
    use coverage_msgs::geometry_msgs::{PoseArray, PoseStamped, TwistStamped};
    use coverage_msgs::nav_msgs::OccupancyGrid;
    use coverage_msgs::rosgraph_msgs::Clock;
    use coverage_msgs::sensor_msgs::BatteryState;
    use coverage_msgs::tf2_msgs::TFMessage;
    use coverage_msgs::visualization_msgs::MarkerArray;
    use coverage_msgs::RosMessage;

    #[test]
    fn names_map_to_their_entries_and_types() {
        let cases: Vec<(String, &str)> = vec![
            (ASSIGNMENTS.to_owned(), RegionAssignment::TYPE_NAME),
            (POSES.to_owned(), PoseArray::TYPE_NAME),
            (pose(3), PoseStamped::TYPE_NAME),
            (battery_state(2), BatteryState::TYPE_NAME),
            (CLOCK.to_owned(), Clock::TYPE_NAME),
            (DIAGNOSTICS.to_owned(), DiagnosticArray::TYPE_NAME),
            (crate::operator::STATE_TOPIC.to_owned(), DiagnosticArray::TYPE_NAME),
            (density_patch(12), DensityPatch::TYPE_NAME),
            (region_status(2), RegionStatus::TYPE_NAME),
            (density_grid(6), OccupancyGrid::TYPE_NAME),
            (cmd_vel(1), TwistStamped::TYPE_NAME),
            (controller_status(40), ControllerStatus::TYPE_NAME),
            (MARKERS.to_owned(), MarkerArray::TYPE_NAME),
            (TARGETS.to_owned(), OccupancyGrid::TYPE_NAME),
            (CF_CMD_FULL_STATE.to_owned(), FullState::TYPE_NAME),
            (TF.to_owned(), TFMessage::TYPE_NAME),
            (CF_POSE.to_owned(), PoseStamped::TYPE_NAME),
            (CF_STATUS.to_owned(), coverage_msgs::crazyflie_interfaces::Status::TYPE_NAME),
        ];
        assert_eq!(cases.len(), TOPICS.len(), "every entry is checked");
        for (name, ty) in cases {
            let spec = spec_of(&name).unwrap_or_else(|| panic!("{name} has no entry"));
            assert_eq!(spec.type_name, ty, "{name}");
        }
        assert_eq!(generic_name("/robot_x/pose"), "/robot_x/pose");
        assert_eq!(generic_name("/robot_/pose"), "/robot_/pose");
        assert!(spec_of("/robot_1/unknown").is_none());
    }

    #[test]
    fn qos_follows_the_class() {
        use ros2_client::qos::{Durability, History};
        assert_eq!(qos_of(ASSIGNMENTS, 4).history, History::KeepLast { depth: 4 });
        assert_eq!(qos_of(ASSIGNMENTS, 4).durability, Durability::TransientLocal);
        assert_eq!(qos_of(&density_grid(1), 4).history, History::KeepLast { depth: 1 });
        assert_eq!(qos_of(&cmd_vel(2), 4), qos::stream());
        assert_eq!(qos_of(MARKERS, 4), qos::display());
        assert_eq!(qos_of(TARGETS, 4).durability, Durability::Volatile, "matches ros2 topic pub's default writer");
        assert_eq!(qos_of(TARGETS, 4).history, History::KeepLast { depth: 1 });
        assert_eq!(qos_of(TF, 4), qos::sampled(qos::STREAM_DEPTH), "best effort: a lost pose is superseded");
        assert_eq!(qos_of(CF_CMD_FULL_STATE, 4), qos::stream());
    }

    #[test]
    fn the_operator_state_is_latched_and_every_operator_service_is_in_the_table() {
        use coverage_msgs::std_srvs::{SetBool, Trigger};
        use coverage_msgs::RosService;
        use ros2_client::qos::{Durability, History};
        let q = qos_of(crate::operator::STATE_TOPIC, 4);
        assert_eq!((q.durability, q.history), (Durability::TransientLocal, History::KeepLast { depth: 1 }));
        let ty = |name: &str| SERVICES.iter().find(|s| s.name == generic_name(name)).map(|s| s.type_name);
        assert_eq!(ty(crate::operator::EMERGENCY_STOP), Some(Trigger::TYPE_NAME));
        assert_eq!(ty(crate::operator::LAND), Some(Trigger::TYPE_NAME));
        assert_eq!(ty(crate::operator::PAUSE), Some(SetBool::TYPE_NAME));
        assert_eq!(ty(&crate::operator::go_home(7)), Some(Trigger::TYPE_NAME));
        assert_eq!(SERVICES.len(), 4);
    }

    #[test]
    fn the_documented_service_table_is_this_one() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/operator.md");
        let doc = std::fs::read_to_string(&path).unwrap();
        let (begin, end) = ("<!-- services:begin -->\n", "<!-- services:end -->");
        let a = doc.find(begin).expect("services:begin marker") + begin.len();
        let b = doc.find(end).expect("services:end marker");
        assert_eq!(
            doc[a..b],
            services_markdown_table(),
            "docs/operator.md's service table differs from topics::SERVICES"
        );
    }

    #[test]
    fn the_documented_topic_table_is_this_one() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/architecture.md");
        let doc = std::fs::read_to_string(&path).unwrap();
        let (begin, end) = ("<!-- topics:begin -->\n", "<!-- topics:end -->");
        let a = doc.find(begin).expect("topics:begin marker") + begin.len();
        let b = doc.find(end).expect("topics:end marker");
        assert_eq!(doc[a..b], markdown_table(), "docs/architecture.md's topic table differs from topics::TOPICS");
    }
}
