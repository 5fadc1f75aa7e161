#!/usr/bin/env python3
"""An rclpy client of /swarm/emergency_stop (std_srvs/srv/Trigger) stills every robot of swarm_sim.

swarm_sim runs with the allocator only (real time, 50 Hz, no controllers): rclpy nodes named
/robot_i/coverage_controller answer every /robot_i/pose with a constant nonzero TwistStamped, so
every robot moves. Once every robot has moved, the test calls /swarm/emergency_stop from rclpy:
the reply must be a success that says so, and from a few steps after the reply on no robot's
pose may change while the steps go on (the controllers keep commanding). A subscriber that joins
after the stop gets the latched /swarm/operator_state (transient local) with `emergency_stopped`.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import DT_NS, N_ROBOTS, STREAM_QOS, check, run_test, spin_until, stamp_ns  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

U = (0.2, 0.1)  # m/s, inside the ±1 m/s box
LATCHED = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     history=HistoryPolicy.KEEP_LAST, depth=1)
SETTLE = 10  # steps after the reply's arrival that may still show motion (samples in flight)
HELD = 50  # steps that must then all show the same positions


def body(node, procs):
    ctls = {i: rclpy.create_node("coverage_controller", namespace=f"/robot_{i}") for i in range(1, N_ROBOTS + 1)}
    pubs = {i: ctls[i].create_publisher(TwistStamped, f"/robot_{i}/cmd_vel", STREAM_QOS) for i in range(1, N_ROBOTS + 1)}
    poses = {i: {} for i in range(1, N_ROBOTS + 1)}  # robot -> step -> (x, y)

    def on_pose(i, m):
        k = stamp_ns(m.header.stamp) // DT_NS
        poses[i][k] = (m.pose.position.x, m.pose.position.y)
        c = TwistStamped()
        c.header.stamp = m.header.stamp
        c.header.frame_id = "world"
        c.twist.linear.x, c.twist.linear.y = U
        pubs[i].publish(c)

    procs.start("task_allocator", "task_allocator")
    procs.start("swarm_sim", "swarm_sim", "--mode", "realtime", "--duration-s", "60")
    spin_until(node, lambda: all(node.get_publishers_info_by_topic(f"/robot_{i}/pose") for i in range(1, N_ROBOTS + 1)),
               30, procs, "swarm_sim's /robot_N/pose publishers in rclpy's graph")
    for i in range(1, N_ROBOTS + 1):
        node.create_subscription(PoseStamped, f"/robot_{i}/pose", lambda m, i=i: on_pose(i, m), STREAM_QOS)

    def moved(i):
        p = poses[i]
        return len(p) >= 2 and p[min(p)] != p[max(p)]

    spin_until(node, lambda: all(moved(i) for i in poses), 40, procs, "every robot moving on rclpy's commands")
    client = node.create_client(Trigger, "/swarm/emergency_stop")
    spin_until(node, client.service_is_ready, 20, procs, "/swarm/emergency_stop served")
    future = client.call_async(Trigger.Request())
    spin_until(node, future.done, 10, procs, "the reply of /swarm/emergency_stop")
    reply = future.result()
    print(f"reply: success={reply.success} message={reply.message!r}")
    check(reply.success, f"emergency stop refused: {reply.message}")
    check("emergency stop" in reply.message, f"the reply does not say what was done: {reply.message!r}")
    k_reply = max(max(p) for p in poses.values())
    spin_until(node, lambda: all(max(p) >= k_reply + SETTLE + HELD for p in poses.values()), 30, procs,
               f"{SETTLE + HELD} more steps of every robot's pose after the stop")
    for i, p in poses.items():
        held = [p[k] for k in sorted(p) if k >= k_reply + SETTLE]
        check(len(held) >= HELD // 2, f"robot {i}: only {len(held)} poses after the stop")
        check(all(x == held[0] for x in held), f"robot {i} moved after the emergency stop: {held[0]} .. {held[-1]}")
    states = []
    node.create_subscription(DiagnosticArray, "/swarm/operator_state", states.append, LATCHED)
    spin_until(node, lambda: states, 10, procs, "the latched /swarm/operator_state")
    check(states[-1].status[0].message == "emergency_stopped", f"state {states[-1].status[0].message!r}")
    for c in ctls.values():
        c.destroy_node()


if __name__ == "__main__":
    run_test("operator_services", body)
