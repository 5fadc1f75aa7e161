#!/usr/bin/env python3
"""rclpy's AsyncParameterClient against every Rust node (ROS 2 parameter services over Fast DDS):

- list: every node offers its documented parameters (README "Parameters");
- get / describe: values and types match config/paper.yaml and the node's flags;
- set: a live value is accepted and read back; a read-only one, an out-of-range one and one of the
  wrong type are rejected with a reason;
- live: the controllers' approach gain set before the run shapes their first command
  (u = γ_p (c^j − p) for a robot that starts outside its region), and swarm_sim's rate_hz changes
  the /clock rate of the running real-time simulation.
"""
import json
import math
import rclpy
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (COMMON, DT_NS, N_REGIONS, N_ROBOTS, ROOT, STREAM_QOS, bin_dir, check, run_test,  # noqa: E402
                    spin_until, stamp_ns)
from geometry_msgs.msg import TwistStamped  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

SELECTION = {"scenario", "regions", "start", "dt_s", "use_sim_time"}
EXPECTED = {
    "/task_allocator": SELECTION | {"kmeans_seed", "maco_seed", "maco_ants", "maco_iterations", "maco_evaporation",
                                    "exhaustive_optimum"},
    "/region_1/density_server": SELECTION | {"region", "resolution_m", "grid_rate_hz", "max_ahead_steps"},
    "/robot_1/coverage_controller": SELECTION | {"approach_gain_per_s", "barrier_gain", "stale_after_ms", "robot",
                                                 "radius_m", "collision_distance_m", "max_speed_mps"},
    "/swarm_sim": SELECTION | {"rate_hz", "cmd_timeout_ms", "progress", "diagnostics_rate_hz", "mode", "duration_s", "max_speed_mps",
                               "robots", "record", "cmd_from_controller_only"},
}
GAIN = 0.02  # 1/s: small enough that γ_p (c − p) stays inside the ±1 m/s box


def call(node, request, what, timeout=10.0):
    """`request()` sends one service request and returns its future; its answer, within `timeout`.
    Sent once: a request sent right after `wait_for_services` is answered even when the server
    has not yet matched this client's response reader (it holds the reply until then)."""
    fut, deadline = request(), time.monotonic() + timeout
    while not fut.done() and time.monotonic() <= deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if fut.done():
        return fut.result()
    raise AssertionError(f"no answer to {what} within {timeout} s")


def value_of(pv):
    return {ParameterType.PARAMETER_BOOL: pv.bool_value, ParameterType.PARAMETER_INTEGER: pv.integer_value,
            ParameterType.PARAMETER_DOUBLE: pv.double_value, ParameterType.PARAMETER_STRING: pv.string_value}.get(
                pv.type, None)


class Client:
    def __init__(self, node, name):
        self.node, self.name = node, name
        self.c = AsyncParameterClient(node, name)
        if not self.c.wait_for_services(timeout_sec=15.0):
            seen = sorted(n for n, _ in node.get_service_names_and_types() if n.startswith(name + "/"))
            raise AssertionError(f"{name}: parameter services not ready within 15 s (the graph lists {seen})")

    def list(self):
        return set(call(self.node, lambda: self.c.list_parameters(), f"{self.name} list_parameters").result.names)

    def get(self, *names):
        vals = call(self.node, lambda: self.c.get_parameters(list(names)), f"{self.name} get_parameters").values
        return [value_of(v) for v in vals]

    def types(self, *names):
        return [d.type for d in self.describe(*names)]

    def describe(self, *names):
        return call(self.node, lambda: self.c.describe_parameters(list(names)), f"{self.name} describe_parameters").descriptors

    def set(self, name, value):
        r = call(self.node, lambda: self.c.set_parameters([Parameter(name, value=value)]), f"{self.name} set {name}")
        return r.results[0]


def allocation():
    """Layer 1 of the test scenario from `swarm allocate --json` (0-based robots and regions)."""
    out = Path(tempfile.mkdtemp(prefix="interop-params-")) / "allocation.json"
    subprocess.run([str(bin_dir() / "swarm"), "allocate", *COMMON, "--json", str(out)], capture_output=True,
                   cwd=ROOT, timeout=60, check=True)
    return json.loads(out.read_text())


def inside(p, hull, margin=0.05):
    """p strictly inside the convex polygon (counter-clockwise or clockwise), by `margin` metres."""
    sign = 0
    for a, b in zip(hull, hull[1:] + hull[:1]):
        ex, ey = b[0] - a[0], b[1] - a[1]
        cross = (ex * (p[1] - a[1]) - ey * (p[0] - a[0])) / math.hypot(ex, ey)
        if abs(cross) < margin:
            return None  # too close to an edge to call
        s = 1 if cross > 0 else -1
        if sign and s != sign:
            return False
        sign = s
    return True


def body(early, procs):
    from common import start_system
    import rclpy
    alloc = allocation()
    start_system(procs, sim=False)
    # A participant that joins the running system, as `ros2 param` does. (The test's first rclpy
    # participant, which existed before the nodes, has been seen to never match some of their
    # service endpoints although the graph lists them: see the interop notes in the README.)
    ctx = rclpy.Context()
    ctx.init()
    node = rclpy.create_node("interop_parameters", context=ctx)
    try:
        checks(node, procs, alloc)
    finally:
        node.destroy_node()
        ctx.try_shutdown()


def checks(node, procs, alloc):

    # ---- list / get / describe on the nodes that are up ----
    clients = {name: Client(node, name) for name in ["/task_allocator"] +
               [f"/region_{j}/density_server" for j in range(1, N_REGIONS + 1)] +
               [f"/robot_{i}/coverage_controller" for i in range(1, N_ROBOTS + 1)]}
    for name, c in clients.items():
        kind = "/region_1/density_server" if "density" in name else "/robot_1/coverage_controller" \
            if "controller" in name else name
        got = c.list()
        check(got == EXPECTED[kind], f"{name}: parameters {sorted(got)}, expected {sorted(EXPECTED[kind])}")
    # Density servers and controllers learn the plan from their assignment: wait until every one has.
    for name, c in clients.items():
        if name != "/task_allocator":
            spin_until(None, lambda c=c: c.get("regions") == [N_REGIONS], 20, procs, f"{name} to learn its assignment")
    ctl = clients["/robot_1/coverage_controller"]
    vals = ctl.get("approach_gain_per_s", "barrier_gain", "collision_distance_m", "max_speed_mps", "robot",
                   "regions", "scenario", "stale_after_ms")
    check(vals == [1.0, 10.0, 0.15, 1.0, 1, N_REGIONS, "clustered-heterogeneous", 500],
          f"robot 1's controller parameters: {vals}")
    check(ctl.types("approach_gain_per_s", "robot", "scenario", "use_sim_time") ==
          [ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_STRING,
           ParameterType.PARAMETER_BOOL], "describe_parameters types")
    # describe: the README's parameter table (description, range, read-only), as `ros2 param describe` shows it.
    gain, stale, robot, sim_time = ctl.describe("approach_gain_per_s", "stale_after_ms", "robot", "use_sim_time")
    check(not gain.read_only and gain.description and [(r.from_value, r.to_value) for r in gain.floating_point_range]
          == [(0.0, 100.0)] and "greater than 0" in gain.additional_constraints,
          f"approach_gain_per_s descriptor: {gain}")
    check(not stale.read_only and [(r.from_value, r.to_value, r.step) for r in stale.integer_range] == [(1, 600000, 1)],
          f"stale_after_ms descriptor: {stale}")
    check(robot.read_only and robot.description and not robot.integer_range, f"robot descriptor: {robot}")
    check(sim_time.read_only, f"use_sim_time descriptor: {sim_time}")
    for name, c in clients.items():
        ds = c.describe(*sorted(c.list()))
        check(all(d.description and d.description != "(description missing, not implemented)" for d in ds),
              f"{name}: parameters without a description: {[d.name for d in ds if not d.description]}")
    r = clients["/region_2/density_server"].get("region", "resolution_m")
    check(r == [2, 0.125], f"density server 2: region, resolution_m = {r}")
    r = clients["/task_allocator"].get("maco_ants", "maco_iterations", "maco_evaporation")
    check(r == [10, 1000, 0.2], f"task_allocator M-ACO parameters {r} (Table 2: N = 10, M = 1000, ρ = 0.2)")

    # ---- rejected sets come back with a reason ----
    for name, value, why in [("robot", 99, "read-only"), ("approach_gain_per_s", -1.0, "(0, 100]"),
                             ("stale_after_ms", 0, "from 1 to"), ("collision_distance_m", 0.3, "read-only")]:
        res = ctl.set(name, value)
        check(not res.successful and why in res.reason, f"set {name} = {value}: {res.successful}, '{res.reason}'")
    res = ctl.set("approach_gain_per_s", 3)  # an integer for a double parameter
    check(not res.successful and res.reason, f"set approach_gain_per_s to an integer: '{res.reason}'")
    res = clients["/region_1/density_server"].set("resolution_m", 0.5)
    check(not res.successful and "read-only" in res.reason, f"density resolution_m: '{res.reason}'")
    check(ctl.get("robot", "approach_gain_per_s") == [1, 1.0], "rejected sets changed nothing")

    # ---- live: every controller's approach gain before the run ----
    for i in range(1, N_ROBOTS + 1):
        c = clients[f"/robot_{i}/coverage_controller"]
        res = c.set("approach_gain_per_s", GAIN)
        check(res.successful, f"robot {i}: set approach_gain_per_s: '{res.reason}'")
        check(c.get("approach_gain_per_s") == [GAIN], f"robot {i}: gain reads back")

    first = {}

    def on_cmd(i, m):
        if stamp_ns(m.header.stamp) == 0:
            first.setdefault(i, (m.twist.linear.x, m.twist.linear.y))
    for i in range(1, N_ROBOTS + 1):
        node.create_subscription(TwistStamped, f"/robot_{i}/cmd_vel", lambda m, i=i: on_cmd(i, m), STREAM_QOS)
    clocks = []
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(time.monotonic()), STREAM_QOS)
    # 5 Hz: a rate a loaded 2-core machine sustains with debug builds (the rate check below needs it).
    procs.start("swarm_sim", "swarm_sim", "--mode", "realtime", "--duration-s", "600", "--rate-hz", "5")
    spin_until(node, lambda: len(first) == N_ROBOTS, 30, procs, lambda: f"step-0 cmd_vel of all robots ({first})")
    outside = 0
    for r in alloc["robots"]:
        i, p = r["id"] + 1, r["base"]
        reg = alloc["region_list"][r["region"]]
        if inside(p, reg["hull"]) is not False:
            continue
        outside += 1
        c = reg["centroid"]
        want = (GAIN * (c[0] - p[0]), GAIN * (c[1] - p[1]))
        got = first[i]
        check(math.hypot(got[0] - want[0], got[1] - want[1]) < 1e-6,
              f"robot {i} starts outside region {r['region'] + 1}: first cmd_vel {got}, expected γ_p (c − p) = {want}")
    check(outside >= 1, "no robot starts outside its region: the live-gain check saw nothing")

    # ---- live: swarm_sim's real-time step rate ----
    sim = Client(node, "/swarm_sim")
    got = sim.list()
    check(got == EXPECTED["/swarm_sim"], f"/swarm_sim: parameters {sorted(got)}")
    check(sim.get("rate_hz", "mode", "robots") == [5.0, "realtime", N_ROBOTS], "swarm_sim values")

    def period(samples=8):
        """Median wall interval between the next `samples` + 1 /clock arrivals, s."""
        start = len(clocks)
        spin_until(node, lambda: len(clocks) >= start + samples + 1, samples * 2 + 10, procs, "/clock samples")
        ts = clocks[start:start + samples + 1]
        gaps = sorted(b - a for a, b in zip(ts, ts[1:]))
        return gaps[len(gaps) // 2]
    before = period()
    res = sim.set("rate_hz", 2.0)
    check(res.successful, f"set rate_hz = 2: '{res.reason}'")
    res = sim.set("rate_hz", 0.0)
    check(not res.successful and "[0.01, 1000]" in res.reason, f"set rate_hz = 0: '{res.reason}'")
    # A period of 1e300 s panicked the node; the rule refuses it and the node keeps running.
    for name in ("rate_hz", "diagnostics_rate_hz"):
        res = sim.set(name, 1e-300)
        check(not res.successful and "0.01" in res.reason, f"set {name} = 1e-300: '{res.reason}'")
    after = period(5)
    check(0.15 < before < 0.25 and 0.4 < after < 0.6,
          f"/clock every {before * 1e3:.0f} ms at 5 Hz, every {after * 1e3:.0f} ms after rate_hz := 2")
    check(sim.get("rate_hz") == [2.0], "rate_hz reads back")
    procs.check_alive()
    print(f"  {outside} robots checked against γ_p (c − p); /clock every {before * 1e3:.0f} ms → {after * 1e3:.0f} ms")


if __name__ == "__main__":
    run_test("parameters", body)
