#!/usr/bin/env python3
# interop-timeout-s: 420
"""Participants that exist before the nodes start see the whole graph (as a stale `ros2` daemon or an
open RViz do): over STARTS starts of the demo layout, a graph-only rclpy participant and one with
subscriptions, both created before the Rust nodes, list within 5 s of the nodes' start-up every node,
service and endpoint (publishers and subscriptions of every topic, the parameter services' request and
reply endpoints and `ros_discovery_info` included) that a participant created after the start-up lists.

The defect this guards (vendor/rustdds/PATCHED.md, 0023): RustDDS sent its discovery data without a
source timestamp, and Fast DDS files a reader's pending samples of different writers by source
timestamp, so a repaired sample of a Rust participant's SEDP writer could be filed behind a later one
and never delivered: the early participant missed those endpoints (the node names too, when the lost
one was the `ros_discovery_info` writer) for good.
"""
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import N_REGIONS, N_ROBOTS, STREAM_QOS, Procs, check, run_test, wait_logs  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from geometry_msgs.msg import PoseArray, TwistStamped  # noqa: E402
from rcl_interfaces.msg import ParameterEvent  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

STARTS = int(os.environ.get("EARLY_GRAPH_STARTS", "20"))
WITHIN_S = 5.0
OURS = "interop_"

EXPECTED_NODES = {("task_allocator", "/"), ("swarm_sim", "/")}
EXPECTED_NODES |= {("density_server", f"/region_{j}") for j in range(1, N_REGIONS + 1)}
EXPECTED_NODES |= {("coverage_controller", f"/robot_{i}") for i in range(1, N_ROBOTS + 1)}


class Participant:
    """An rclpy node in its own Context (its own DDS participant)."""

    def __init__(self, name: str, subscribe: bool = False):
        self.ctx = Context()
        self.ctx.init()
        self.node = rclpy.create_node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.received = 0
        if subscribe:
            def got(_):
                self.received += 1
            self.node.create_subscription(PoseArray, "/swarm/poses", got, STREAM_QOS)
            self.node.create_subscription(TwistStamped, "/robot_1/cmd_vel", got, STREAM_QOS)
            self.node.create_subscription(Clock, "/clock", got, 10)
            self.node.create_subscription(ParameterEvent, "/parameter_events", got, 10)

    def spin(self):
        self.ex.spin_once(timeout_sec=0.0)

    def view(self):
        """(nodes, services, endpoints) of the Rust nodes as this participant's graph lists them;
        an endpoint is (topic, kind, gid), over every topic including the hidden ones."""
        n = self.node
        nodes = {(name, ns) for name, ns in n.get_node_names_and_namespaces() if not name.startswith(OURS)}
        services = {(s, tuple(t)) for s, t in n.get_service_names_and_types() if OURS not in s}
        eps = set()
        for topic, _ in n.get_topic_names_and_types(no_demangle=True):
            for kind, infos in (("pub", n.get_publishers_info_by_topic(topic, no_mangle=True)),
                                ("sub", n.get_subscriptions_info_by_topic(topic, no_mangle=True))):
                eps |= {(topic, kind, bytes(i.endpoint_gid).hex()) for i in infos
                        if not i.node_name.startswith(OURS)}
        return nodes, services, eps

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def one_start(k: int):
    """Early participants, then the nodes; returns what each early one misses 5 s after start-up."""
    early = {"graph-only": Participant(f"{OURS}early_graph_{k}"),
             "subscribing": Participant(f"{OURS}early_sub_{k}", subscribe=True)}
    procs = Procs(f"early_graph/start_{k:02d}")
    late = None
    try:
        # The early participants announce themselves before any Rust participant exists.
        t = time.monotonic() + 0.5
        while time.monotonic() < t:
            for p in early.values():
                p.spin()
            time.sleep(0.02)  # nothing to wait on: the participants only have to exist first
        procs.start("task_allocator", "task_allocator")
        for j in range(1, N_REGIONS + 1):
            procs.start(f"density_server_{j}", "density_server", "--region", str(j),
                        "--ros-args", "-r", f"__ns:=/region_{j}", "-r", "__node:=density_server")
        for i in range(1, N_ROBOTS + 1):
            procs.start(f"coverage_controller_{i}", "coverage_controller", "--robot", str(i))
        procs.start("swarm_sim", "swarm_sim", "--mode", "realtime", "--duration-s", "60")
        # Start-up is over when every node has logged its first line after discovery and the sim
        # has had step 0 answered by every robot.
        ready = {"task_allocator": f"region {N_REGIONS}/{N_REGIONS}:",
                 "swarm_sim": "every robot answered step 0"}
        ready.update({f"density_server_{j}": f"region {j}: serving robots" for j in range(1, N_REGIONS + 1)})
        ready.update({f"coverage_controller_{i}": f"robot {i}: region" for i in range(1, N_ROBOTS + 1)})
        wait_logs(procs, ready, 30)
        t_up = time.monotonic()
        late = Participant(f"{OURS}late_{k}")
        while time.monotonic() < t_up + WITHIN_S:
            for p in (*early.values(), late):
                p.spin()
            time.sleep(0.02)  # the graph caches fill on DDS's threads; spinning only serves the subscriptions
        seen = {name: p.view() for name, p in early.items()}
        # The reference: the late participant's view once it holds every expected node and has not
        # changed for 1 s.
        ref, since, deadline = None, time.monotonic(), time.monotonic() + 15
        while time.monotonic() < deadline:
            late.spin()
            v = late.view()
            if v != ref:
                ref, since = v, time.monotonic()
            elif EXPECTED_NODES <= v[0] and time.monotonic() - since >= 1.0:
                break
            time.sleep(0.05)  # polling the graph: no event for "nothing changed"
        check(EXPECTED_NODES <= ref[0], f"start {k}: the late participant lists only {sorted(ref[0])}")
        procs.check_alive()
        missing = {}
        for name, (nodes, services, eps) in seen.items():
            m = (ref[0] - nodes, ref[1] - services, ref[2] - eps)
            if any(m):
                missing[name] = m
        counts = tuple(len(x) for x in ref)
        got = early["subscribing"].received
        return missing, counts, got
    finally:
        procs.stop()
        for p in (*early.values(), *([late] if late else [])):
            p.close()


def body(node, procs):
    failures = []
    t0 = time.monotonic()
    for k in range(STARTS):
        missing, (n, s, e), got = one_start(k)
        for who, (mn, ms, me) in missing.items():
            failures.append(f"start {k}, {who}: {len(mn)} of {n} nodes, {len(ms)} of {s} services, "
                            f"{len(me)} of {e} endpoints missing {WITHIN_S:.0f} s after start-up; nodes "
                            f"{sorted(mn)}, endpoints {sorted(me)[:6]}")
        print(f"start {k}: {n} nodes, {s} services, {e} endpoints; early participants missing "
              f"{ {w: tuple(len(x) for x in m) for w, m in missing.items()} or 'nothing'}; "
              f"the subscribing one received {got} samples", flush=True)
        check(got > 0, f"start {k}: the early subscribing participant received nothing")
    check(not failures, f"{len(failures)} early participants of {2 * STARTS} missed part of the graph:\n  "
          + "\n  ".join(failures))
    print(f"info: {STARTS} starts in {time.monotonic() - t0:.0f} s, both early participants saw the whole "
          f"graph each time")


if __name__ == "__main__":
    run_test("early_graph", body)
