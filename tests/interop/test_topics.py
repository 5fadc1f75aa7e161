#!/usr/bin/env python3
"""(b) rclpy receives /robot_1/pose, /robot_1/cmd_vel, /clock and /swarm/poses from the running demo
system (real time, 50 Hz) with sane values."""
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (DT_NS, FIELD, MAX_SPEED, N_ROBOTS, STREAM_QOS, check, finite, run_test, spin_until,  # noqa: E402
                    start_system, stamp_ns)
from geometry_msgs.msg import PoseArray, PoseStamped, TwistStamped  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

WANT = 100  # samples of each topic: 2 s of sim time at 50 Hz


def body(node, procs):
    got = {"clock": [], "pose": [], "cmd": [], "poses": []}
    # Subscribe once the nodes are up (like `ros2 topic echo` on a running system); see test_graph.py
    # for what a participant that was there before the nodes can miss.
    start_system(procs)
    node.create_subscription(Clock, "/clock", lambda m: got["clock"].append(m), STREAM_QOS)
    node.create_subscription(PoseStamped, "/robot_1/pose", lambda m: got["pose"].append(m), STREAM_QOS)
    node.create_subscription(TwistStamped, "/robot_1/cmd_vel", lambda m: got["cmd"].append(m), STREAM_QOS)
    node.create_subscription(PoseArray, "/swarm/poses", lambda m: got["poses"].append(m), STREAM_QOS)
    spin_until(node, lambda: all(len(v) >= WANT for v in got.values()), 40, procs,
               lambda: f"{WANT} samples on each of /clock, /robot_1/pose, /robot_1/cmd_vel, /swarm/poses "
                       f"(have {({k: len(v) for k, v in got.items()})})")
    print("received " + ", ".join(f"{k} {len(v)}" for k, v in got.items()))

    # /clock: steps k·dt, strictly increasing after the start-up re-sends of step 0.
    clock = [stamp_ns(m.clock) for m in got["clock"]]
    check(all(c % DT_NS == 0 for c in clock), f"/clock values not multiples of dt: {clock[:10]}")
    moving = [c for c in clock if c > 0]
    check(len(moving) >= WANT // 2, f"/clock does not advance: {clock[:10]} … {clock[-5:]}")
    check(all(b > a for a, b in zip(moving, moving[1:])), f"/clock not increasing: {moving[:20]}")
    gaps = [(b - a) // DT_NS for a, b in zip(moving, moving[1:])]
    check(sum(gaps) <= 2 * len(gaps), f"/clock skips many steps: {gaps}")

    # /robot_1/pose: frame world, stamps on steps, position finite and inside the field, orientation unit.
    pose_by_step = {}
    for m in got["pose"]:
        p, q = m.pose.position, m.pose.orientation
        check(m.header.frame_id == "world", f"/robot_1/pose frame_id {m.header.frame_id!r}")
        s = stamp_ns(m.header.stamp)
        check(s % DT_NS == 0, f"/robot_1/pose stamp {s} ns is not a step")
        check(finite(p.x, p.y, p.z, q.x, q.y, q.z, q.w), f"/robot_1/pose not finite: {m}")
        check(FIELD[0] <= p.x <= FIELD[1] and FIELD[0] <= p.y <= FIELD[1], f"/robot_1/pose outside the field: {p}")
        check(abs(p.z) < 1e-12, f"/robot_1/pose z = {p.z}")
        check(abs(q.x**2 + q.y**2 + q.z**2 + q.w**2 - 1) < 1e-9, f"/robot_1/pose orientation not unit: {q}")
        pose_by_step[s // DT_NS] = (p.x, p.y)
    # Every pose stamp is a /clock value we saw (the sim publishes both for every step).
    csteps = {c // DT_NS for c in clock}
    inside = {k for k in pose_by_step if min(csteps) <= k <= max(csteps)}
    check(len(inside) >= WANT // 2 and inside <= csteps, "/robot_1/pose stamps that are not /clock steps")
    # Speed from successive poses ≤ max speed (commands are clamped to |u_x|,|u_y| ≤ 1 m/s).
    ks = sorted(pose_by_step)
    for a, b in zip(ks, ks[1:]):
        (xa, ya), (xb, yb) = pose_by_step[a], pose_by_step[b]
        v = math.hypot(xb - xa, yb - ya) / ((b - a) * DT_NS * 1e-9)
        check(v <= MAX_SPEED * math.sqrt(2) + 1e-6, f"robot 1 moved at {v:.3f} m/s between steps {a} and {b}")
    check(pose_by_step[ks[-1]] != pose_by_step[ks[0]], "robot 1 never moved")

    # /swarm/poses: all robots, same stamps and robot 1's entry equals /robot_1/pose of that step.
    matched = 0
    for m in got["poses"]:
        check(m.header.frame_id == "world", f"/swarm/poses frame_id {m.header.frame_id!r}")
        check(len(m.poses) == N_ROBOTS, f"/swarm/poses has {len(m.poses)} poses")
        s = stamp_ns(m.header.stamp) // DT_NS
        for p in m.poses:
            check(finite(p.position.x, p.position.y), "/swarm/poses not finite")
            check(FIELD[0] <= p.position.x <= FIELD[1] and FIELD[0] <= p.position.y <= FIELD[1],
                  f"/swarm/poses outside the field: {p.position}")
        if s in pose_by_step:
            matched += 1
            check((m.poses[0].position.x, m.poses[0].position.y) == pose_by_step[s],
                  f"step {s}: /swarm/poses[0] {m.poses[0].position} != /robot_1/pose {pose_by_step[s]}")
    check(matched >= WANT // 2, f"only {matched} /swarm/poses steps also seen on /robot_1/pose")

    # /robot_1/cmd_vel: finite, within the speed box (the CBF-QP's bounds), stamped with a pose's step.
    stamped_like_pose = 0
    for m in got["cmd"]:
        u = m.twist.linear
        check(finite(u.x, u.y, u.z), f"/robot_1/cmd_vel not finite: {u}")
        check(abs(u.x) <= MAX_SPEED + 1e-6 and abs(u.y) <= MAX_SPEED + 1e-6, f"/robot_1/cmd_vel outside the box: {u}")
        s = stamp_ns(m.header.stamp)
        check(s % DT_NS == 0, f"/robot_1/cmd_vel stamp {s} is not a step")
        stamped_like_pose += (s // DT_NS) in pose_by_step
    check(stamped_like_pose >= WANT // 2, f"only {stamped_like_pose} cmd_vel stamps equal a received pose stamp")
    check(any(math.hypot(m.twist.linear.x, m.twist.linear.y) > 1e-3 for m in got["cmd"]),
          "robot 1 is only ever commanded zero")
    print(f"clock {moving[0] * 1e-9:.2f}..{moving[-1] * 1e-9:.2f} s; robot 1 "
          f"{pose_by_step[ks[0]]} -> ({pose_by_step[ks[-1]][0]:.3f}, {pose_by_step[ks[-1]][1]:.3f})")


if __name__ == "__main__":
    run_test("topics", body)
