#!/usr/bin/env python3
"""(d) An rclpy publisher of /robot_N/pose (a robot driven from outside) is consumed by coverage_controller.

No swarm_sim: task_allocator, the density server of robot 1's region and coverage_controller 1 run as
processes; rclpy plays the simulator for them. For k = 0, 1, …: it publishes /swarm/poses (all robots,
the others parked at their bases) and /robot_1/pose stamped k·0.02 s, waits for the controller's
/robot_1/cmd_vel stamped with that stamp, and integrates robot 1 with it (p += u·dt).
The density server needs /swarm/poses to publish the robot's patch; the controller (started with
--pose-source topic) needs its pose, the swarm's poses, its patch and its region assignment.

Then an rclpy publisher of /swarm/targets (nav_msgs/OccupancyGrid, default QoS as `ros2 topic pub`
uses) replaces the targeted grids: a map with the wrong resolution is refused with a warning naming
it, a good one makes the allocator publish plan version 2, which the density server takes.
"""
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (DT, DT_NS, MAX_SPEED, N_ROBOTS, STREAM_QOS, check, finite, robot_bases, run_test,  # noqa: E402
                    spin_until, stamp_ns, stamp_of, wait_logs)
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, TwistStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid  # noqa: E402

STEPS = 50
RESEND = 0.25  # s: re-publish a step that got no answer (volatile samples sent before matching are lost)


def body(node, procs):
    bases, regions = robot_bases()
    region = regions[1]
    pos = dict(bases)
    cmds = {}  # step -> (ux, uy)
    bad = []

    def on_cmd(m):
        s = stamp_ns(m.header.stamp)
        if s % DT_NS:
            bad.append(f"cmd_vel stamp {s} ns is not a step")
        cmds.setdefault(s // DT_NS, (m.twist.linear.x, m.twist.linear.y))

    pose_pub = node.create_publisher(PoseStamped, "/robot_1/pose", STREAM_QOS)
    poses_pub = node.create_publisher(PoseArray, "/swarm/poses", STREAM_QOS)
    procs.start("task_allocator", "task_allocator")
    procs.start(f"density_server_{region}", "density_server", "--region", str(region))
    # --pose-source topic: the controller reads its own pose from /robot_1/pose (the others from
    # /swarm/poses), not from its density patch.
    procs.start("coverage_controller_1", "coverage_controller", "--robot", "1", "--pose-source", "topic")
    wait_logs(procs, {"task_allocator": "region 3/3:", f"density_server_{region}": f"region {region}: serving robots",
                      "coverage_controller_1": "robot 1: region"}, 20)
    node.create_subscription(TwistStamped, "/robot_1/cmd_vel", on_cmd, STREAM_QOS)
    # Matched: the controller reads both topics, the density server /swarm/poses.
    spin_until(node, lambda: pose_pub.get_subscription_count() >= 1 and poses_pub.get_subscription_count() >= 2,
               30, procs, "the controller and density server to subscribe /robot_1/pose and /swarm/poses")

    def publish_step(k):
        stamp = stamp_of(k * DT_NS)
        arr = PoseArray()
        arr.header.stamp, arr.header.frame_id = stamp, "world"
        for i in range(1, N_ROBOTS + 1):
            p = Pose()
            p.position.x, p.position.y = pos[i]
            p.orientation.w = 1.0
            arr.poses.append(p)
        poses_pub.publish(arr)
        ps = PoseStamped()
        ps.header.stamp, ps.header.frame_id = stamp, "world"
        ps.pose.position.x, ps.pose.position.y = pos[1]
        ps.pose.orientation.w = 1.0
        pose_pub.publish(ps)

    track = [pos[1]]
    t_first = None
    for k in range(STEPS):
        deadline = time.monotonic() + (30 if k == 0 else 5)
        while k not in cmds:
            publish_step(k)
            until = min(deadline, time.monotonic() + RESEND)
            spin_until(node, lambda: k in cmds or time.monotonic() >= until, deadline - time.monotonic() + 1,
                       procs, f"the controller's cmd_vel for step {k}")
            check(k in cmds or time.monotonic() < deadline, f"no cmd_vel stamped with step {k} ({k * DT:.2f} s)")
        if k == 0:
            t_first = time.monotonic()
        ux, uy = cmds[k]
        check(finite(ux, uy), f"step {k}: non-finite command ({ux}, {uy})")
        check(abs(ux) <= MAX_SPEED + 1e-6 and abs(uy) <= MAX_SPEED + 1e-6, f"step {k}: command ({ux}, {uy}) outside the box")
        pos[1] = (pos[1][0] + ux * DT, pos[1][1] + uy * DT)
        track.append(pos[1])
    check(not bad, bad[:3])
    # Commands only for steps we published (stamped with the pose's stamp, never another step).
    check(set(cmds) <= set(range(STEPS + 1)), f"cmd_vel for steps never published: {sorted(set(cmds) - set(range(STEPS + 1)))}")
    speeds = [math.hypot(*cmds[k]) for k in range(STEPS)]
    check(max(speeds) > 0.1, f"the controller only commands ~zero: max |u| = {max(speeds):.4f}")
    # Robot 1's base is east of its region (Q3 lies at x ≤ 5.5 m): the controller drives it west.
    (x0, y0), (x1, y1) = track[0], track[-1]
    print(f"region {region}; robot 1 driven from ({x0:.3f}, {y0:.3f}) to ({x1:.3f}, {y1:.3f}) in {STEPS} steps; "
          f"|u| {min(speeds):.3f}..{max(speeds):.3f} m/s; {STEPS - 1} steps in {time.monotonic() - t_first:.2f} s")
    check(x1 < x0 - 0.1, "robot 1 was not driven toward its region (west)")
    targets_map(node, procs, region)


def targets_map(node, procs, region):
    """A new targets map: refused when bad, taken (plan version 2) when good."""
    nx = ny = 20  # config/paper.yaml: the field [-0.5, 19.5]² of 1 m grids
    grids = [(ix, iy) for ix in range(2, 6) for iy in range(2, 6)] + [(ix, iy) for ix in range(14, 18) for iy in range(14, 18)]

    def grid_map(resolution):
        m = OccupancyGrid()
        m.header.frame_id = "world"
        m.info.resolution, m.info.width, m.info.height = resolution, nx, ny
        m.info.origin.position.x = m.info.origin.position.y = -0.5
        m.info.origin.orientation.w = 1.0
        data = [0] * (nx * ny)
        for ix, iy in grids:
            data[iy * nx + ix] = 100
        m.data = data
        return m

    pub = node.create_publisher(OccupancyGrid, "/swarm/targets", 10)
    spin_until(node, lambda: pub.get_subscription_count() >= 1, 30, procs, "the allocator to subscribe /swarm/targets")
    logs = {label: log for label, _, log in procs.procs}

    def logged(label, text):
        return text in logs[label].read_text(errors="replace")

    pub.publish(grid_map(0.5))
    spin_until(None, lambda: logged("task_allocator", "/swarm/targets: dropped a sample (invalid): info.resolution = 0.5 m"),
               20, procs, "the allocator's warning about the bad map")
    check(not logged("task_allocator", "plan version 2"), "a bad map made a new plan version")
    pub.publish(grid_map(1.0))
    spin_until(None, lambda: logged("task_allocator", f"new targets map ({len(grids)} grids): plan version 2"), 20, procs,
               "plan version 2 for the new map")
    spin_until(None, lambda: logged(f"density_server_{region}", "plan version 2"), 20, procs,
               "the density server to take plan version 2")
    print(f"targets map of {len(grids)} grids taken: plan version 2; a map at 0.5 m/cell refused")


if __name__ == "__main__":
    run_test("external_pose_drives_controller", body)
