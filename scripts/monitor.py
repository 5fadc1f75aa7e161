#!/usr/bin/env python3
"""Live monitor of a running coverage-swarm system (rclpy).

    . PREFIX/setup.sh   # the project's messages (bash scripts/build-msgs.sh PREFIX); optional
    .venv/bin/python scripts/monitor.py [--robots N] [--every S] [--duration S] [--out PREFIX]

Subscribes /clock (rosgraph_msgs/Clock), /robot_N/pose (geometry_msgs/PoseStamped; robots 1..N with
--robots, else every /robot_N/pose topic that appears) and swarm_sim's /diagnostics
(diagnostic_msgs/DiagnosticArray, 2 Hz by default: `ros2 param set /swarm_sim diagnostics_rate_hz 10`).
With the project's interface package coverage_swarm_msgs importable it also subscribes every
/region_J/status (RegionStatus: ζ^j and its integrals at every recorded step) and each monitored robot's
/robot_N/controller_status (ControllerStatus: the controller's QP counters, inside_region, input age);
without it, it says so once and uses /diagnostics alone.
About once a second it prints the sim time, total and per-region coverage ζ (per region from the region
statuses when there are some), and per robot the speed from its last two poses (distance / stamp
difference, m/s), the staleness (wall time since its last pose arrived, ms), its actuator-clamp and
QP-fallback counts and its diagnostic level. On Ctrl-C (or --duration s of wall time after the first
pose arrived, so discovery time does not count) it writes
  PREFIX.csv              wall_s, sim_s, robot, x, y, speed_mps (one row per pose after the first)
  PREFIX-zeta.csv         wall_s, sim_s, region ('total' or J), zeta (one row per region per /diagnostics)
  PREFIX-health.csv       wall_s, sim_s, robot, level, speed_mps, cmd_age_ms, clamped, cmd_timeouts, qp_solves,
                          qp_fallbacks, stale_events (one row per robot per /diagnostics)
  PREFIX-regions.csv      wall_s, sim_s, step, region, coverage_ratio, density_integral, model_integral
                          (one row per RegionStatus; with coverage_swarm_msgs)
  PREFIX-controllers.csv  wall_s, sim_s, step, robot, inside_region, mass, input_age_s, stale_events and the
                          qp_* counters (one row per ControllerStatus; with coverage_swarm_msgs)
  PREFIX.png              ζ(t) (total and per region) and every robot's speed over sim time (matplotlib, Agg)
Default PREFIX: out/monitor/monitor-<time>.
"""
import argparse
import csv
import math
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
from rosgraph_msgs.msg import Clock

try:  # the project's own messages, built by scripts/build-msgs.sh
    from coverage_swarm_msgs.msg import ControllerStatus, RegionStatus
except ImportError:
    ControllerStatus = RegionStatus = None

ROOT = Path(__file__).resolve().parents[1]
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                 history=HistoryPolicy.KEEP_LAST, depth=16)
POSE_TOPIC = re.compile(r"^/robot_(\d+)/pose$")
REGION_STATUS_TOPIC = re.compile(r"^/region_(\d+)/status$")
CONTROLLER_KEYS = ["inside_region", "mass", "input_age_s", "stale_events", "qp_solves", "qp_clamped", "qp_solved",
                   "qp_almost_solved", "qp_fallbacks", "qp_binding_rows_total", "qp_max_iterations"]
STATUS_NAME = re.compile(r"^coverage_swarm: (swarm|region_(\d+)|robot_(\d+))$")
HEALTH_KEYS = ["speed_mps", "cmd_age_ms", "clamped", "cmd_timeouts", "qp_solves", "qp_fallbacks", "stale_events"]
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


def secs(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


class Monitor:
    def __init__(self, node, robots):
        self.node = node
        self.t0 = time.monotonic()
        self.sim = None  # latest /clock, s
        self.last = {}  # robot -> (stamp_s, x, y, wall_rx)
        self.speed = {}  # robot -> m/s
        self.rows = []  # (wall_s, sim_s, robot, x, y, speed)
        self.subs = {}
        self.fixed_robots = bool(robots)
        self.zeta = {}  # 'total' or region J -> latest ζ
        self.health = {}  # robot -> (level, {key: value})
        self.zrows = []  # (wall_s, sim_s, region, zeta)
        self.hrows = []  # (wall_s, sim_s, robot, level, *HEALTH_KEYS)
        self.typed = RegionStatus is not None
        self.region_subs = {}  # region J -> subscription of /region_J/status
        self.region = {}  # region J -> latest RegionStatus
        self.rrows = []  # (wall_s, sim_s, step, region, coverage_ratio, density_integral, model_integral)
        self.controller_subs = {}  # robot -> subscription of /robot_N/controller_status
        self.crows = []  # (wall_s, sim_s, step, robot, *CONTROLLER_KEYS)
        node.create_subscription(Clock, "/clock", self.on_clock, QOS)
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, QOS)
        if robots:
            for i in range(1, robots + 1):
                self.subscribe(i)
        if not self.typed:
            print("monitor: coverage_swarm_msgs not found (bash scripts/build-msgs.sh PREFIX && . PREFIX/setup.sh): "
                  "region and controller statuses come from /diagnostics only", file=sys.stderr)
        if not robots or self.typed:
            self.discover()
            node.create_timer(1.0, self.discover)

    def on_clock(self, m):
        self.sim = secs(m.clock)

    def on_diagnostics(self, m):
        now = time.monotonic() - self.t0
        sim = secs(m.header.stamp)
        for st in m.status:
            n = STATUS_NAME.match(st.name)
            if not n:
                continue
            kv = {v.key: v.value for v in st.values}
            level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
            if n[1] == "swarm" or n[2]:
                region = "total" if n[1] == "swarm" else int(n[2])
                z = float(kv.get("zeta", "nan"))
                self.zeta[region] = z
                self.zrows.append((now, sim, region, z))
            else:
                i = int(n[3])
                self.health[i] = (LEVELS.get(level, str(level)), kv)
                self.hrows.append((now, sim, i, LEVELS.get(level, str(level)), *[kv.get(k, "") for k in HEALTH_KEYS]))

    def subscribe(self, i):
        if i not in self.subs:
            self.subs[i] = self.node.create_subscription(PoseStamped, f"/robot_{i}/pose",
                                                         lambda m, i=i: self.on_pose(i, m), QOS)
        if self.typed and i not in self.controller_subs:
            self.controller_subs[i] = self.node.create_subscription(
                ControllerStatus, f"/robot_{i}/controller_status", lambda m, i=i: self.on_controller(i, m), QOS)

    def discover(self):
        for name, types in self.node.get_topic_names_and_types():
            m = POSE_TOPIC.match(name)
            if m and "geometry_msgs/msg/PoseStamped" in types and not self.fixed_robots:
                self.subscribe(int(m[1]))
            r = REGION_STATUS_TOPIC.match(name)
            if r and self.typed and "coverage_swarm_msgs/msg/RegionStatus" in types and int(r[1]) not in self.region_subs:
                j = int(r[1])
                self.region_subs[j] = self.node.create_subscription(RegionStatus, name,
                                                                    lambda m, j=j: self.on_region(j, m), QOS)

    def on_region(self, j, m):
        self.region[j] = m
        self.rrows.append((time.monotonic() - self.t0, secs(m.header.stamp), m.step, j, m.coverage_ratio,
                           m.density_integral, m.model_integral))

    def on_controller(self, i, m):
        self.crows.append((time.monotonic() - self.t0, secs(m.header.stamp), m.step, i,
                           *[getattr(m, k) for k in CONTROLLER_KEYS]))

    def on_pose(self, i, m):
        now = time.monotonic()
        t, x, y = secs(m.header.stamp), m.pose.position.x, m.pose.position.y
        prev = self.last.get(i)
        if prev is not None and t > prev[0]:
            v = math.hypot(x - prev[1], y - prev[2]) / (t - prev[0])
            self.speed[i] = v
            self.rows.append((now - self.t0, t, i, x, y, v))
        if prev is None or t >= prev[0]:
            self.last[i] = (t, x, y, now)

    def line(self):
        now = time.monotonic()
        sim = "—" if self.sim is None else f"{self.sim:8.2f} s"
        parts = []
        for i in sorted(self.subs):
            if i not in self.last:
                parts.append(f"r{i}: no pose")
                continue
            _, x, y, rx = self.last[i]
            v = self.speed.get(i)
            vs = "  —  " if v is None else f"{v:5.3f}"
            h = ""
            if i in self.health:
                level, kv = self.health[i]
                h = f" clamp {kv.get('clamped', '?')} fb {kv.get('qp_fallbacks', '?')} {level}"
            parts.append(f"r{i}: {vs} m/s {1000 * (now - rx):5.0f} ms old ({x:6.2f},{y:6.2f}){h}")
        # ζ^j from the region statuses (every recorded step) when there are some, else from /diagnostics.
        per_region = {j: m.coverage_ratio for j, m in self.region.items()} or \
            {j: z for j, z in self.zeta.items() if j != "total"}
        regions = " ".join(f"Q{j} {z:.3f}" for j, z in sorted(per_region.items()))
        if "total" in self.zeta:
            zeta = f"ζ {self.zeta['total']:.4f} ({regions})"
        else:
            zeta = f"ζ — (no /diagnostics yet{'; ' + regions if regions else ''})"
        return f"sim {sim} | {zeta} | " + (" | ".join(parts) if parts else "no robots yet")

    def write(self, prefix):
        prefix.parent.mkdir(parents=True, exist_ok=True)
        csv_path, png_path = prefix.with_suffix(".csv"), prefix.with_suffix(".png")
        zeta_path = prefix.with_name(prefix.name + "-zeta.csv")
        health_path = prefix.with_name(prefix.name + "-health.csv")
        written = []
        if self.typed:
            regions_path = prefix.with_name(prefix.name + "-regions.csv")
            controllers_path = prefix.with_name(prefix.name + "-controllers.csv")
            with open(regions_path, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["wall_s", "sim_s", "step", "region", "coverage_ratio", "density_integral", "model_integral"])
                for r in self.rrows:
                    w.writerow([f"{r[0]:.4f}", f"{r[1]:.3f}", r[2], r[3], repr(r[4]), repr(r[5]), repr(r[6])])
            with open(controllers_path, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(["wall_s", "sim_s", "step", "robot", *CONTROLLER_KEYS])
                for r in self.crows:
                    w.writerow([f"{r[0]:.4f}", f"{r[1]:.3f}", *r[2:4], int(r[4]), *[repr(x) for x in r[5:]]])
            written = [regions_path, controllers_path]
        with open(zeta_path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["wall_s", "sim_s", "region", "zeta"])
            for r in self.zrows:
                w.writerow([f"{r[0]:.4f}", f"{r[1]:.3f}", r[2], repr(r[3])])
        with open(health_path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["wall_s", "sim_s", "robot", "level", *HEALTH_KEYS])
            for r in self.hrows:
                w.writerow([f"{r[0]:.4f}", f"{r[1]:.3f}", *r[2:]])
        with open(csv_path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["wall_s", "sim_s", "robot", "x", "y", "speed_mps"])
            for r in self.rows:
                w.writerow([f"{r[0]:.4f}", f"{r[1]:.3f}", r[2], repr(r[3]), repr(r[4]), f"{r[5]:.6f}"])
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, (zax, ax) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
        # ζ^j from the region statuses (finer) when there are some, else from /diagnostics.
        zr = [(r[0], r[1], r[3], r[4]) for r in self.rrows] or self.zrows
        pts = sorted((r[1], r[3]) for r in self.zrows if r[2] == "total")
        zax.plot([p[0] for p in pts], [p[1] for p in pts], label="ζ", lw=2)
        for region in sorted({r[2] for r in zr if r[2] != "total"}):
            pts = sorted((r[1], r[3]) for r in zr if r[2] == region)
            zax.plot([p[0] for p in pts], [p[1] for p in pts], label=f"ζ^{region}", lw=1)
        zax.set_ylabel("coverage ratio ζ")
        zax.set_title("coverage-swarm: ζ from /diagnostics" + (" and /region_J/status" if self.rrows else "")
                      + ", speeds from /robot_N/pose")
        zax.grid(alpha=0.3)
        if self.zrows or zr:
            zax.legend(loc="upper right", fontsize=8, ncol=2)
        for i in sorted({r[2] for r in self.rows}):
            pts = sorted((r[1], r[5]) for r in self.rows if r[2] == i)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], label=f"robot {i}", lw=1)
        ax.set_xlabel("sim time (s)")
        ax.set_ylabel("speed (m/s)")
        ax.grid(alpha=0.3)
        if self.rows:
            ax.legend(loc="upper right", fontsize=8, ncol=2)
        fig.tight_layout()
        fig.savefig(png_path, dpi=110)
        plt.close(fig)
        return [csv_path, zeta_path, health_path, *written, png_path]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    ap.add_argument("--robots", type=int, help="monitor robots 1..N (default: every /robot_N/pose discovered)")
    ap.add_argument("--every", type=float, default=1.0, help="print interval, s (default 1)")
    ap.add_argument("--duration", type=float, help="stop S seconds (wall time) after the first pose (default: Ctrl-C)")
    ap.add_argument("--out", type=Path, help="output prefix (default out/monitor/monitor-<time>)")
    a = ap.parse_args()
    prefix = a.out or ROOT / "out" / "monitor" / f"monitor-{datetime.now():%Y%m%d-%H%M%S}"
    rclpy.init()
    node = rclpy.create_node("swarm_monitor")
    mon = Monitor(node, a.robots)
    next_print = time.monotonic() + a.every
    first = None  # wall time of the first pose: --duration counts from there
    try:
        while rclpy.ok():
            now = time.monotonic()
            if first is None and mon.last:
                first = now
            if a.duration is not None and first is not None and now - first >= a.duration:
                break
            if now >= next_print:
                print(mon.line(), flush=True)
                next_print = now + a.every
            rclpy.spin_once(node, timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    paths = mon.write(prefix)
    print(f"monitor: {len(mon.rows)} speed samples of {len(mon.subs)} robots, {len(mon.zrows)} ζ and "
          f"{len(mon.hrows)} health samples, {len(mon.rrows)} region and {len(mon.crows)} controller statuses "
          f"-> {', '.join(map(str, paths))}", file=sys.stderr)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
