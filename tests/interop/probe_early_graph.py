"""Probe (not a test; run.sh runs only test_*.py): what an rclpy participant that exists before the
nodes start sees of their graph, against one that starts after them.

    ROS_DOMAIN_ID=<free id> .venv/bin/python tests/interop/probe_early_graph.py

Starts an rclpy node, then the demo layout (tests/interop/common.py) with swarm_viz, waits WAIT
seconds (default 8) and prints the node, service and publisher counts both participants see, the
nodes only the late one sees, the `ros_discovery_info` writers (raw DDS topic) only the late one
knows, and every participant's GUID prefix (to read a capture of scripts/rtps-sniff.py). Node logs go to out/interop/early_graph-d<domain>/.
"""
import os, sys, time
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Procs, start_system, N_ROBOTS, N_REGIONS
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

def graph(node):
    nodes = {f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces()}
    srvs = {s for s, _ in node.get_service_names_and_types()}
    pe = node.count_publishers("/parameter_events")
    topics = {t for t, _ in node.get_topic_names_and_types()}
    pubs = sum(node.count_publishers(t) for t in topics)
    return nodes, srvs, pe, topics, pubs

rclpy.init()
early = rclpy.create_node("early_probe")
procs = Procs("early_graph")
t0 = time.monotonic()
try:
    start_system(procs, sim=True)
    procs.start("swarm_viz", "swarm_viz")
    tstart = time.monotonic()
    for _ in range(int(float(os.environ.get("WAIT", "8")) / 0.05)):
        rclpy.spin_once(early, timeout_sec=0.05)
    e = graph(early)
    ctx = Context(); rclpy.init(context=ctx)
    late = rclpy.create_node("late_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx); ex.add_node(late)
    d = time.monotonic() + 6
    while time.monotonic() < d:
        ex.spin_once(timeout_sec=0.05)
    l = graph(late)
    print(f"early: nodes {len(e[0])} services {len(e[1])} /parameter_events pubs {e[2]} topics {len(e[3])} publishers {e[4]}")
    print(f"late : nodes {len(l[0])} services {len(l[1])} /parameter_events pubs {l[2]} topics {len(l[3])} publishers {l[4]}")
    print("nodes missing early:", sorted(l[0] - e[0]))
    # The raw DDS writers of the graph topic each participant knows (its SEDP view), by prefix.
    rdi = lambda n: {bytes(i.endpoint_gid[:12]).hex() for i in n.get_publishers_info_by_topic("ros_discovery_info", no_mangle=True)}
    e_rdi, l_rdi = rdi(early), rdi(late)
    print(f"ros_discovery_info writers: early knows {len(e_rdi)}, late {len(l_rdi)}; only late:", sorted(l_rdi - e_rdi))
    for i in late.get_publishers_info_by_topic("/parameter_events"):
        print("prefix", bytes(i.endpoint_gid[:12]).hex(), i.node_namespace, i.node_name)
    print("services missing early:", len(l[1] - e[1]), sorted(l[1] - e[1])[:8])
finally:
    procs.stop()
