#!/usr/bin/env python3
"""Jazzy conformance of a Rust node (swarm_viz, started with use_sim_time) against rclpy:

- first samples: 20 fresh rclpy clients (each its own Context, so its own DDS participant, as every
  `ros2 param get` is) send one get_parameters request as soon as `wait_for_service` returns, and
  every one is answered, well inside Fast DDS's heartbeat period.
  The mechanism (vendor/rustdds-patches, "a preemptive ACKNACK has readerSNState base 0"): the
  client's request writer often sends before the Rust request reader has matched it, so the reader
  drops that first sample. On matching, the reader sends a preemptive ACKNACK; Fast DDS answers it
  with a HEARTBEAT at once only when its base is 0, and otherwise repairs the sample at its next
  periodic HEARTBEAT, 3 s later (its default heartbeat period). So each answer must come well inside
  those 3 s: the bound below is half of it, a property of the repair path, not a speed target (the
  latency figures: scripts/measure-first-request.py).
- single samples: 20 fresh rclpy publishers (each its own participant, as `ros2 topic pub --once` is,
  with its QoS: reliable, volatile, keep-last 1) wait for task_allocator's `/swarm/targets`
  subscription, publish one map each (a bad one: the allocator refuses it with a warning and
  changes nothing) and stay up; every map reaches the allocator within the same bound. (`/clock`
  is best effort, as rclcpp's clock subscription: a sample sent before the reader matched its
  writer is not repaired there, in Jazzy's nodes either.)
- sim time: with an rclpy `/clock` publisher (rosgraph_msgs/msg/Clock) at a fixed time T, the node's
  parameter event after a set is stamped T: the node's clock follows a standard `/clock` publisher
  (vendor/ros2-client-patches: its spinner subscribed `/clock` as builtin_interfaces/msg/Time).
"""
import re
import sys
import time
from contextlib import contextmanager
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import check, run_test, spin_until, stamp_ns, wait_logs  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rcl_interfaces.msg import ParameterEvent  # noqa: E402
from rcl_interfaces.srv import GetParameters  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from nav_msgs.msg import OccupancyGrid  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402

TRIES = 20
FAST_DDS_HEARTBEAT_PERIOD_S = 3.0
BOUND_S = FAST_DDS_HEARTBEAT_PERIOD_S / 2


@contextmanager
def fresh_participant(name: str):
    """An rclpy node in a Context of its own (its own DDS participant, as each `ros2` command
    has) and its executor; shut down on exit."""
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node(name, context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        try:
            yield node, ex
        finally:
            ex.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def first_request(i: int):
    """One fresh participant: (seconds from sending to the answer, the answer or None)."""
    with fresh_participant(f"first_request_{i}") as (node, ex):
        cli = node.create_client(GetParameters, "/swarm_viz/get_parameters")
        check(cli.wait_for_service(timeout_sec=20.0), f"try {i}: /swarm_viz/get_parameters not seen within 20 s")
        t0 = time.monotonic()
        fut = cli.call_async(GetParameters.Request(names=["rate_hz"]))
        while not fut.done() and time.monotonic() - t0 < 2 * FAST_DDS_HEARTBEAT_PERIOD_S + 2:
            ex.spin_once(timeout_sec=0.01)
        dt = time.monotonic() - t0
        return dt, fut.result() if fut.done() else None


SIM_TIME = Time(sec=1234, nanosec=500_000_000)


def follows_sim_time(node, procs):
    """An rclpy /clock at SIM_TIME; a set of swarm_viz's rate_hz; its parameter event's stamp."""
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    events = []
    node.create_subscription(ParameterEvent, "/parameter_events",
                             lambda m: events.append(m) if m.node == "/swarm_viz" else None,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    timer = node.create_timer(0.05, lambda: clock_pub.publish(Clock(clock=SIM_TIME)))
    try:
        # The node's spinner must have matched this /clock writer and taken a sample: wait for its
        # subscription, then give it a few samples before the set.
        spin_until(node, lambda: clock_pub.get_subscription_count() > 0, 15, procs, "a /clock subscription")
        t_end = time.monotonic() + 1.0
        spin_until(node, lambda: time.monotonic() > t_end, 5, procs, "a few /clock samples")
        client = AsyncParameterClient(node, "/swarm_viz")
        check(client.wait_for_services(timeout_sec=15.0), "/swarm_viz parameter services")
        fut = client.set_parameters([Parameter("rate_hz", value=4.0)])
        spin_until(node, fut.done, 10, procs, "the answer to set rate_hz")
        check(fut.result().results[0].successful, f"set rate_hz = 4.0: {fut.result().results[0].reason}")
        changed = lambda: [e for e in events if any(p.name == "rate_hz" for p in e.changed_parameters)]  # noqa: E731
        spin_until(node, lambda: changed(), 10, procs, "swarm_viz's parameter event for rate_hz")
        got = stamp_ns(changed()[0].stamp)
        check(got == stamp_ns(SIM_TIME), f"the parameter event is stamped {got * 1e-9:.3f} s; with use_sim_time it "
                                         f"must be the /clock time {stamp_ns(SIM_TIME) * 1e-9:.3f} s")
        print(f"info: with use_sim_time, the parameter event is stamped with the rclpy /clock ({got * 1e-9:.3f} s)")
    finally:
        node.destroy_timer(timer)
        node.destroy_publisher(clock_pub)


def bad_map(i: int):
    """A /swarm/targets map the allocator refuses (0.5 m cells on its 1 m grid), distinct per try."""
    m = OccupancyGrid()
    m.header.frame_id = "world"
    m.header.stamp = Time(sec=i)
    m.info.resolution, m.info.width, m.info.height = 0.5, 20, 20
    m.info.origin.position.x = m.info.origin.position.y = -0.5
    m.info.origin.orientation.w = 1.0
    m.data = [100] * 400
    return m


def refusals(log) -> int:
    """Maps the allocator has refused so far, from its rate-limited warnings (one line a second at
    most, counting the ones it held back: "(N times since the last report)")."""
    n = 0
    for line in log.read_text(errors="replace").splitlines():
        if "/swarm/targets: dropped a sample" in line:
            m = re.search(r"\((\d+) times since the last report\)", line)
            n += int(m[1]) if m else 1
    return n


def single_samples(procs):
    """TRIES fresh participants each publish one map once the allocator's reader has matched;
    returns the delays until the allocator's warning for it."""
    log = procs.logdir / "task_allocator.log"
    wait_logs(procs, {"task_allocator": "region 3/3:"}, 20)
    delays, last_line = [], None
    for i in range(TRIES):
        # The allocator logs at most one refusal a second: start each try after that window.
        if last_line is not None:
            time.sleep(max(0.0, 1.1 - (time.monotonic() - last_line)))  # the node's documented log rate
        before = refusals(log)
        with fresh_participant(f"single_sample_{i}") as (node, ex):
            pub = node.create_publisher(OccupancyGrid, "/swarm/targets",
                                        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
            deadline = time.monotonic() + 20
            while pub.get_subscription_count() == 0:
                check(time.monotonic() < deadline, f"try {i}: no /swarm/targets subscription matched within 20 s")
                ex.spin_once(timeout_sec=0.01)
            t0 = time.monotonic()
            pub.publish(bad_map(i))
            seen = None
            while seen is None and time.monotonic() - t0 < 2 * FAST_DDS_HEARTBEAT_PERIOD_S + 2:
                ex.spin_once(timeout_sec=0.01)
                if refusals(log) > before:
                    seen = time.monotonic() - t0
            procs.check_alive()
            check(seen is not None, f"try {i}: the single map of a fresh publisher never reached the allocator "
                                    f"(delivered so far: {[round(d, 3) for d in delays]})")
            delays.append(seen)
            last_line = time.monotonic()
    return delays


def body(node, procs):
    procs.start("swarm_viz", "swarm_viz", "--ros-args", "-p", "use_sim_time:=true")
    wait_logs(procs, {"swarm_viz": "swarm_viz: ROS_DOMAIN_ID"}, 20)
    times = []
    for i in range(TRIES):
        dt, res = first_request(i)
        procs.check_alive()
        check(res is not None, f"try {i}: the first request of a fresh client got no answer in {dt:.1f} s "
                               f"(answered so far: {[round(t, 3) for t in times]})")
        check(len(res.values) == 1 and res.values[0].double_value == 5.0,
              f"try {i}: rate_hz came back as {res.values} (expected the default 5.0)")
        times.append(dt)
    slow = [round(t, 3) for t in times if t >= BOUND_S]
    print(f"info: {TRIES} first requests answered after {min(times) * 1e3:.1f}–{max(times) * 1e3:.1f} ms")
    check(not slow, f"{len(slow)} of {TRIES} first requests waited for a periodic HEARTBEAT (answered after "
                    f"{slow} s; bound {BOUND_S} s): a sample sent before the reader matched its writer was "
                    f"repaired only by the writer's heartbeat period")
    follows_sim_time(node, procs)
    procs.start("task_allocator", "task_allocator")
    delays = single_samples(procs)
    print(f"info: {TRIES} single samples from fresh publishers refused by the allocator after "
          f"{min(delays) * 1e3:.0f}–{max(delays) * 1e3:.0f} ms (reading its log included)")
    slow = [round(d, 3) for d in delays if d >= BOUND_S]
    check(not slow, f"{len(slow)} of {TRIES} single samples waited for a periodic HEARTBEAT (seen after {slow} s; "
                    f"bound {BOUND_S} s)")


if __name__ == "__main__":
    run_test("conformance", body)
