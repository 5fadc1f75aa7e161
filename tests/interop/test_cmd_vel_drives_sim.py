#!/usr/bin/env python3
"""(c) An rclpy publisher of /robot_N/cmd_vel moves a robot in swarm_sim; another node's does not.

swarm_sim runs alone (real time, 50 Hz, no controllers): rclpy nodes named
/robot_i/coverage_controller answer every /robot_i/pose with a TwistStamped stamped with that pose's
stamp — a constant U for robot 1, zero for the others (the sim starts stepping once every robot has
answered step 0). Robot 1 must move by U·dt a step, although the test's own node (not robot 1's
controller) sends robot 1 −U for each step just before its controller does (the sim takes the
first command of a step): swarm_sim takes a robot's commands only from the writer its participant
announced (ros_discovery_info, as rmw_fastrtps publishes it) as that robot's controller. The
others must not move.
"""
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import DT, DT_NS, N_ROBOTS, STREAM_QOS, check, run_test, spin_until, stamp_ns  # noqa: E402
import rclpy  # noqa: E402
from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402

U = (0.5, 0.25)  # m/s, inside the ±1 m/s box
STEPS = 100  # 2 s of sim time


def body(node, procs):
    ctls = {i: rclpy.create_node("coverage_controller", namespace=f"/robot_{i}") for i in range(1, N_ROBOTS + 1)}
    pubs = {i: ctls[i].create_publisher(TwistStamped, f"/robot_{i}/cmd_vel", STREAM_QOS) for i in range(1, N_ROBOTS + 1)}
    rogue = node.create_publisher(TwistStamped, "/robot_1/cmd_vel", STREAM_QOS)
    poses = {i: {} for i in range(1, N_ROBOTS + 1)}  # robot -> step -> (x, y)

    def on_pose(i, m):
        k = stamp_ns(m.header.stamp) // DT_NS
        poses[i][k] = (m.pose.position.x, m.pose.position.y)
        c = TwistStamped()
        c.header.stamp = m.header.stamp
        c.header.frame_id = "world"
        if i == 1:
            c.twist.linear.x, c.twist.linear.y = -U[0], -U[1]
            rogue.publish(c)
        c.twist.linear.x, c.twist.linear.y = U if i == 1 else (0.0, 0.0)
        pubs[i].publish(c)

    # swarm_sim learns the plan from the allocator's assignments.
    procs.start("task_allocator", "task_allocator")
    procs.start("swarm_sim", "swarm_sim", "--mode", "realtime", "--duration-s", "60")
    # Subscribe once rclpy has discovered the sim's pose writers (rclpy joins as a late reader).
    spin_until(node, lambda: all(node.get_publishers_info_by_topic(f"/robot_{i}/pose") for i in range(1, N_ROBOTS + 1)),
               30, procs, "swarm_sim's /robot_N/pose publishers in rclpy's graph")
    for i in range(1, N_ROBOTS + 1):
        node.create_subscription(PoseStamped, f"/robot_{i}/pose", lambda m, i=i: on_pose(i, m), STREAM_QOS)
    spin_until(node, lambda: max(poses[1], default=0) >= STEPS, 40, procs,
               f"robot 1's pose of step {STEPS} (swarm_sim must start stepping on rclpy's commands)")
    p = poses[1]
    k0, k1 = min(p), max(p)
    check(k0 == 0, f"first pose seen is of step {k0}, expected 0 (the sim waits for every robot's step-0 answer)")
    (x0, y0), (x1, y1) = p[k0], p[k1]
    dx, dy = x1 - x0, y1 - y0
    want = (U[0] * DT * (k1 - k0), U[1] * DT * (k1 - k0))
    print(f"robot 1 moved ({dx:.4f}, {dy:.4f}) m in {k1 - k0} steps; U·t = ({want[0]:.4f}, {want[1]:.4f})")
    # Every step applies the latest command, which is always U: the displacement is exact up to rounding.
    check(math.hypot(dx - want[0], dy - want[1]) < 1e-6, f"displacement ({dx}, {dy}) != U·t {want}")
    # Per step as well (steps seen consecutively).
    for k in sorted(p):
        if k > 0 and k - 1 in p:
            sx, sy = p[k][0] - p[k - 1][0], p[k][1] - p[k - 1][1]
            check(abs(sx - U[0] * DT) < 1e-9 and abs(sy - U[1] * DT) < 1e-9, f"step {k}: moved ({sx}, {sy})")
    for i in range(2, N_ROBOTS + 1):
        if poses[i]:
            a, b = poses[i][min(poses[i])], poses[i][max(poses[i])]
            check(a == b, f"robot {i} was commanded zero but moved from {a} to {b}")


if __name__ == "__main__":
    run_test("cmd_vel_drives_sim", body)
