#!/usr/bin/env python3
"""How long the first request of a fresh ROS 2 client waits, against a Rust node and, interleaved in
the same run, against an rclpy node (the reference).

    .venv/bin/python scripts/measure-first-request.py [--tries N] [--bin-dir DIR]

Starts swarm_viz (from --bin-dir, default target/release) and an rclpy node with a `rate_hz`
parameter, both on this shell's ROS_DOMAIN_ID (give it a domain nobody else uses). Each try creates
a fresh rclpy Context (its own DDS participant, as each `ros2 param get` has), waits for the
server's get_parameters service and times one request, alternating between the two servers.
Prints, per server, the median, 90th percentile and maximum latency and how many took 100 ms or more.
"""
import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rcl_interfaces.srv import GetParameters  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RCLPY_SERVER = """
import rclpy, sys
rclpy.init()
n = rclpy.create_node("reference_server")
n.declare_parameter("rate_hz", 5.0)
print("ready", flush=True)
try:
    rclpy.spin(n)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    pass
"""


def first_request(service: str, i: int) -> float:
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node(f"measure_{i}", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        cli = node.create_client(GetParameters, service)
        if not cli.wait_for_service(timeout_sec=20.0):
            raise SystemExit(f"{service} not seen within 20 s")
        t0 = time.monotonic()
        fut = cli.call_async(GetParameters.Request(names=["rate_hz"]))
        while not fut.done() and time.monotonic() - t0 < 10.0:
            ex.spin_once(timeout_sec=0.005)
        dt = time.monotonic() - t0 if fut.done() else float("inf")
        ex.shutdown()
        node.destroy_node()
        return dt
    finally:
        rclpy.try_shutdown(context=ctx)


def summary(name: str, xs):
    xs = sorted(xs)
    p90 = xs[min(len(xs) - 1, int(0.9 * len(xs)))]
    slow = sum(1 for x in xs if x >= 0.1)
    print(f"{name:<22} n={len(xs):3d}  median {statistics.median(xs) * 1e3:8.1f} ms  p90 {p90 * 1e3:8.1f} ms  "
          f"max {xs[-1] * 1e3:8.1f} ms  >=100 ms: {slow}/{len(xs)}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tries", type=int, default=20, help="requests per server (default 20)")
    ap.add_argument("--bin-dir", default=str(ROOT / "target" / "release"), help="the node binaries")
    a = ap.parse_args()
    viz = subprocess.Popen([str(Path(a.bin_dir) / "swarm_viz")], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, start_new_session=True)
    ref = subprocess.Popen([sys.executable, "-c", RCLPY_SERVER], stdout=subprocess.PIPE, text=True,
                           start_new_session=True)
    try:
        if ref.stdout.readline().strip() != "ready":
            raise SystemExit("the rclpy reference server did not start")
        rust, py = [], []
        for i in range(a.tries):
            rust.append(first_request("/swarm_viz/get_parameters", 2 * i))
            py.append(first_request("/reference_server/get_parameters", 2 * i + 1))
        summary("Rust node (swarm_viz)", rust)
        summary("rclpy node (reference)", py)
    finally:
        for p in (viz, ref):
            p.terminate()
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()


if __name__ == "__main__":
    main()
