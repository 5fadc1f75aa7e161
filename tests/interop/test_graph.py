#!/usr/bin/env python3
"""(a) rclpy's graph API sees every Rust node (name + namespace) and the topics with standard type names;
(b) every topic endpoint of the Rust nodes advertises a valid REP-2011 type hash (`RIHS01_…`, what
`ros2 topic info -v` prints), equal to the one rclpy's own endpoints advertise for the same type (the
project's own messages with the classes rosidl generated from msgs/msg/*.msg; the parameter services'
request and response types from the Jazzy packages' descriptions, tests/interop/type_hashes.py).

The listing is checked from an rclpy participant that joins after the nodes are up (like `ros2 node list`
run against a running system); test_early_graph checks participants that existed before the nodes.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import time  # noqa: E402
import rclpy  # noqa: E402
import importlib  # noqa: E402
import type_hashes  # noqa: E402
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
# The project's own messages (coverage_swarm_msgs, built and sourced by run.sh).
CUSTOM_TOPICS = {"/swarm/region_assignments": "coverage_swarm_msgs/msg/RegionAssignment"}
for i in range(1, N_ROBOTS + 1):
    CUSTOM_TOPICS[f"/robot_{i}/density_patch"] = "coverage_swarm_msgs/msg/DensityPatch"
    CUSTOM_TOPICS[f"/robot_{i}/controller_status"] = "coverage_swarm_msgs/msg/ControllerStatus"
for j in range(1, N_REGIONS + 1):
    CUSTOM_TOPICS[f"/region_{j}/status"] = "coverage_swarm_msgs/msg/RegionStatus"
ALL_TOPICS = {**EXPECTED_TOPICS, **CUSTOM_TOPICS}


def rclpy_hash(node, type_name: str) -> str:
    """The hash rclpy advertises for `type_name` (pkg/msg/Type) on a publisher of its own."""
    topic = "/type_hash_probe/" + type_name.replace("/", "_")
    pkg, _, name = type_name.split("/")
    pub = node.create_publisher(getattr(importlib.import_module(f"{pkg}.msg"), name), topic, 1)
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            infos = node.get_publishers_info_by_topic(topic)
            if infos:
                return str(infos[0].topic_type_hash)
            time.sleep(0.05)
        raise AssertionError(f"rclpy's own publisher of {type_name} not in its graph")
    finally:
        node.destroy_publisher(pub)


def check_type_hashes(node):
    """Every endpoint of a node that is not this test's advertises its type's hash."""
    eps = []
    for topic, _types in node.get_topic_names_and_types():
        if topic.startswith("/type_hash_probe/"):
            continue
        for kind, infos in (("publisher", node.get_publishers_info_by_topic(topic)),
                            ("subscription", node.get_subscriptions_info_by_topic(topic))):
            eps += [(topic, i.topic_type, f"{i.node_namespace.rstrip('/')}/{i.node_name}", kind,
                     str(i.topic_type_hash)) for i in infos if not i.node_name.startswith("interop_")]
    # The parameter services' request and reply endpoints (hidden topics rq/…Request, rr/…Reply)
    # advertise their request and response types' hashes, as rclpy's own services do.
    for topic, _types in node.get_topic_names_and_types(no_demangle=True):
        if not (topic.startswith("rq/") or topic.startswith("rr/")) or "interop_" in topic:
            continue
        for kind, infos in (("publisher", node.get_publishers_info_by_topic(topic, no_mangle=True)),
                            ("subscription", node.get_subscriptions_info_by_topic(topic, no_mangle=True))):
            eps += [(topic, i.topic_type.replace("::dds_::", "/").replace("::", "/").rstrip("_"),
                     f"{i.node_namespace.rstrip('/')}/{i.node_name}", kind, str(i.topic_type_hash))
                    for i in infos if not i.node_name.startswith("interop_")]
    std = type_hashes.standard_hashes(sorted({e[1] for e in eps if "/srv/" in e[1]}))
    want, bad = {}, []
    for topic, typ, who, kind, h in sorted(eps):
        if typ not in want:
            want[typ] = std[typ] if "/srv/" in typ else rclpy_hash(node, typ)
        if h != want[typ]:
            bad.append(f"{who} {kind} {topic} [{typ}]: {h}, expected {want[typ]}")
    check(not bad, f"{len(bad)} of {len(eps)} Rust endpoints advertise a wrong type hash:\n  " + "\n  ".join(bad[:30]))
    print(f"type hashes: {len(eps)} Rust endpoints of {len(want)} types, every hash equal to rclpy's")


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
        check_type_hashes(late)
    finally:
        late.destroy_node()
        ctx.try_shutdown()


if __name__ == "__main__":
    run_test("graph", body)
