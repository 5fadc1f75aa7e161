#!/usr/bin/env python3
"""Record the robots' poses and the coverage ζ of a running coverage-swarm system to CSV (standard types only).

    .venv/bin/python scripts/record_run.py [--robots N] [--duration S] [--out FILE] [--zeta-out FILE]

Subscribes /robot_N/pose (geometry_msgs/PoseStamped) for robots 1..N (--robots) or for every
/robot_N/pose topic that appears (discovered while running), and writes one row per received pose:
`t,robot,x,y` (t = the pose's stamp in seconds: sim time k·dt). From swarm_sim's /diagnostics
(diagnostic_msgs/DiagnosticArray) it writes ζ to the --zeta-out CSV (default: FILE with `-zeta` before
the suffix): `t,region,zeta`, region `total` or J, t the sim time of the sample (2 Hz of wall time by
default; `ros2 param set /swarm_sim diagnostics_rate_hz 20` for more). Stops on Ctrl-C or
--duration seconds (wall time) after the first pose arrived, so discovery time does not eat into the
recording; the CSVs are written either way. Uses ROS_DOMAIN_ID like any ROS 2 tool.

In pandas: `pd.read_csv(FILE).pivot(index="t", columns="robot", values=["x", "y"])`.
"""
import argparse
import csv
import re
import sys
import time
from datetime import datetime
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

ROOT = Path(__file__).resolve().parents[1]
# The nodes' stream QoS: reliable, volatile, keep-last 16.
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                 history=HistoryPolicy.KEEP_LAST, depth=16)
POSE_TOPIC = re.compile(r"^/robot_(\d+)/pose$")
ZETA_NAME = re.compile(r"^coverage_swarm: (swarm|region_(\d+))$")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--robots", type=int, help="record robots 1..N (default: every /robot_N/pose discovered)")
    ap.add_argument("--duration", type=float, help="stop S seconds (wall time) after the first pose (default: Ctrl-C)")
    ap.add_argument("--out", type=Path, help="CSV file (default out/records/poses-<time>.csv)")
    ap.add_argument("--zeta-out", type=Path, help="ζ CSV file (default: --out with -zeta before the suffix)")
    a = ap.parse_args()
    out = a.out or ROOT / "out" / "records" / f"poses-{datetime.now():%Y%m%d-%H%M%S}.csv"
    zeta_out = a.zeta_out or out.with_name(out.stem + "-zeta" + (out.suffix or ".csv"))
    out.parent.mkdir(parents=True, exist_ok=True)
    zeta_out.parent.mkdir(parents=True, exist_ok=True)

    rclpy.init()
    node = rclpy.create_node("record_run")
    rows = []
    zrows = []
    subs = {}

    def on_diagnostics(m):
        t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        for st in m.status:
            n = ZETA_NAME.match(st.name)
            z = next((v.value for v in st.values if v.key == "zeta"), None)
            if n and z is not None:
                zrows.append((t, "total" if n[1] == "swarm" else int(n[2]), float(z)))
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, QOS)

    def subscribe(i):
        if i not in subs:
            subs[i] = node.create_subscription(
                PoseStamped, f"/robot_{i}/pose",
                lambda m, i=i: rows.append((m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, i,
                                            m.pose.position.x, m.pose.position.y)), QOS)
            print(f"record_run: subscribed /robot_{i}/pose", file=sys.stderr)

    def discover():
        for name, types in node.get_topic_names_and_types():
            m = POSE_TOPIC.match(name)
            if m and "geometry_msgs/msg/PoseStamped" in types:
                subscribe(int(m[1]))

    if a.robots:
        for i in range(1, a.robots + 1):
            subscribe(i)
    else:
        discover()
        node.create_timer(1.0, discover)
    reason = "Ctrl-C"
    first = None  # wall time of the first pose: --duration counts from there
    try:
        while rclpy.ok():
            if first is None and rows:
                first = time.monotonic()
            if a.duration is not None and first is not None and time.monotonic() - first >= a.duration:
                reason = f"{a.duration:g} s"
                break
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "robot", "x", "y"])
        for t, i, x, y in sorted(rows, key=lambda r: (r[0], r[1])):
            w.writerow([f"{t:.9f}".rstrip("0").rstrip(".") if t else "0", i, repr(x), repr(y)])
    with open(zeta_out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "region", "zeta"])
        for t, region, z in zrows:
            w.writerow([f"{t:.9f}".rstrip("0").rstrip(".") if t else "0", region, repr(z)])
    print(f"record_run: stopped after {reason}{'' if first is None else ' of poses'}: {len(rows)} poses of {len(subs)} robots -> {out}; "
          f"{len(zrows)} ζ samples -> {zeta_out}", file=sys.stderr)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
