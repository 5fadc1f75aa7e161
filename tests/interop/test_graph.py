#!/usr/bin/env python3
"""(a) rclpy's graph API sees every Rust node (name + namespace) and the topics with standard type names.

The listing is checked from an rclpy participant that joins after the nodes are up (like `ros2 node list`
run against a running system). The test's first participant, which existed before the nodes started,
is also asked, for information only: its node list has been seen to miss some Rust nodes for good (their
`ros_discovery_info` sample did not arrive; topics and data are unaffected) — see the interop notes.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import rclpy  # noqa: E402
from common import N_REGIONS, N_ROBOTS, check, run_test, spin_until, start_system  # noqa: E402

EXPECTED_NODES = {("task_allocator", "/"), ("swarm_sim", "/")}
EXPECTED_NODES |= {("density_server", f"/region_{j}") for j in range(1, N_REGIONS + 1)}
EXPECTED_NODES |= {("coverage_controller", f"/robot_{i}") for i in range(1, N_ROBOTS + 1)}

EXPECTED_TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/swarm/poses": "geometry_msgs/msg/PoseArray",
}
for i in range(1, N_ROBOTS + 1):
    EXPECTED_TOPICS[f"/robot_{i}/pose"] = "geometry_msgs/msg/PoseStamped"
    EXPECTED_TOPICS[f"/robot_{i}/cmd_vel"] = "geometry_msgs/msg/TwistStamped"
# The project's own messages: rclpy can list them without their type support.
CUSTOM_TOPICS = {"/swarm/region_assignments": "coverage_swarm_msgs/msg/RegionAssignment"}
for i in range(1, N_ROBOTS + 1):
    CUSTOM_TOPICS[f"/robot_{i}/density_patch"] = "coverage_swarm_msgs/msg/DensityPatch"
    CUSTOM_TOPICS[f"/robot_{i}/controller_status"] = "coverage_swarm_msgs/msg/ControllerStatus"
for j in range(1, N_REGIONS + 1):
    CUSTOM_TOPICS[f"/region_{j}/status"] = "coverage_swarm_msgs/msg/RegionStatus"
ALL_TOPICS = {**EXPECTED_TOPICS, **CUSTOM_TOPICS}


def body(node, procs):
    start_system(procs)
    # The system is up when every topic has its endpoints (SEDP) and the sim steps (its /clock arrives).
    spin_until(node, lambda: set(ALL_TOPICS) <= set(dict(node.get_topic_names_and_types())), 30, procs,
               "every topic in rclpy's graph")

    ctx = rclpy.Context()
    ctx.init()
    late = rclpy.create_node("interop_graph_late", context=ctx)
    try:
        state = {}

        def graph_complete():
            state["nodes"] = set(late.get_node_names_and_namespaces())
            state["topics"] = dict(late.get_topic_names_and_types())
            return EXPECTED_NODES <= state["nodes"] and set(ALL_TOPICS) <= set(state["topics"])

        try:
            spin_until(None, graph_complete, 20, procs, "every node and topic in a late rclpy participant's graph")
        finally:
            missing_n = EXPECTED_NODES - state.get("nodes", set())
            missing_t = set(ALL_TOPICS) - set(state.get("topics", {}))
            if missing_n or missing_t:
                print(f"missing nodes {sorted(missing_n)}; missing topics {sorted(missing_t)}", file=sys.stderr)
        topics = state["topics"]
        for name, ty in ALL_TOPICS.items():
            # One type each, /clock included: every node's ros2-client spinner subscribes /clock as
            # rosgraph_msgs/msg/Clock (vendor/ros2-client-patches; it was builtin_interfaces/msg/Time).
            check(topics[name] == [ty], f"{name}: rclpy reports types {topics[name]}, expected [{ty}]")
        clock_subs = [(i.node_name, i.topic_type) for i in late.get_subscriptions_info_by_topic("/clock")]
        check(clock_subs and all(ty == ALL_TOPICS["/clock"] for _, ty in clock_subs),
              f"/clock subscriptions {clock_subs}: expected every one of type {ALL_TOPICS['/clock']}")
        check(all(n != "_NODE_NAME_UNKNOWN_" for n, _ in clock_subs),
              f"/clock subscriptions of no known node: {clock_subs}")
        names = late.get_node_names_and_namespaces()
        ours = [n for n in names if n in EXPECTED_NODES]
        check(len(ours) == len(EXPECTED_NODES), f"duplicate node entries: {sorted(ours)}")
        # Who publishes / subscribes what, with which type, as rclpy sees it.
        for topic, node_name, ns in [("/robot_1/pose", "swarm_sim", "/"), ("/clock", "swarm_sim", "/"),
                                     ("/swarm/poses", "swarm_sim", "/"),
                                     ("/robot_1/cmd_vel", "coverage_controller", "/robot_1")]:
            pubs = [(i.node_name, i.node_namespace, i.topic_type) for i in late.get_publishers_info_by_topic(topic)]
            check((node_name, ns, ALL_TOPICS[topic]) in pubs,
                  f"{topic}: publishers {pubs}, expected ({node_name}, {ns}, {ALL_TOPICS[topic]})")
        subs = [(i.node_name, i.node_namespace) for i in late.get_subscriptions_info_by_topic("/robot_1/cmd_vel")]
        check(("swarm_sim", "/") in subs, f"/robot_1/cmd_vel: subscribers {subs}, expected swarm_sim")
        # Controllers take every position from their density patch (--pose-source patch, the
        # default); the density servers read /swarm/poses.
        subs = [(i.node_name, i.node_namespace) for i in late.get_subscriptions_info_by_topic("/swarm/poses")]
        check(("density_server", "/region_1") in subs, f"/swarm/poses: subscribers {subs}")
        subs = [(i.node_name, i.node_namespace) for i in late.get_subscriptions_info_by_topic("/robot_1/density_patch")]
        check(("coverage_controller", "/robot_1") in subs, f"/robot_1/density_patch: subscribers {subs}")
        print(f"graph: {len(EXPECTED_NODES)} nodes, {len(ALL_TOPICS)} topics as expected; /clock types {topics['/clock']}")
    finally:
        late.destroy_node()
        ctx.try_shutdown()
    early_missing = EXPECTED_NODES - set(node.get_node_names_and_namespaces())
    print(f"info: the participant that started before the nodes sees {len(EXPECTED_NODES) - len(early_missing)}"
          f"/{len(EXPECTED_NODES)} of them" + (f" (missing {sorted(early_missing)})" if early_missing else ""))


if __name__ == "__main__":
    run_test("graph", body)
