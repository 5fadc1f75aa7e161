"""Shared helpers of the rclpy interop tests (plain Python, no pytest).

Each test file is a script: `python tests/interop/test_x.py` runs its checks against the release
binaries, exits 0 when they pass and 1 (with the reason and the nodes' log tails) when one fails.
Environment:
  ROS_DOMAIN_ID   the domain of this test (run.sh gives every test its own); default 77 (keep it below 102: higher ids put DDS ports in Linux's ephemeral port range)
  BIN_DIR         the node binaries; default $CARGO_TARGET_DIR/release or <repo>/target/release
  INTEROP_LOGS    where the nodes' stdout/stderr go; default <repo>/out/interop/<test name>-d<domain>
"""

import math
import os
import re
import signal
import subprocess
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("ROS_DOMAIN_ID", "77")
# rclpy (Fast DDS) only looks for peers on this host; the Rust nodes are here too.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

DT = 0.02  # config/paper.yaml dt_s
DT_NS = 20_000_000
FIELD = (-0.5, 19.5)  # config/paper.yaml field, both axes
MAX_SPEED = 1.0  # config/paper.yaml max_speed_mps
N_ROBOTS = 6
N_REGIONS = 3
COMMON = ["--config", str(ROOT / "config/paper.yaml"), "--scenario", "clustered-heterogeneous",
          "--regions", str(N_REGIONS), "--start", "0"]
# Only these read a config; the density servers, controllers and swarm_viz learn the plan from the
# allocator's assignments.
SELECTION_EXES = {"task_allocator", "swarm_sim"}

# The nodes' stream QoS (nodes/src/qos.rs): reliable, volatile, keep-last 16.
STREAM_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                        history=HistoryPolicy.KEEP_LAST, depth=16)


def bin_dir() -> Path:
    if os.environ.get("BIN_DIR"):
        return Path(os.environ["BIN_DIR"])
    return Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release"


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def stamp_of(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def finite(*xs) -> bool:
    return all(math.isfinite(x) for x in xs)


class Failure(AssertionError):
    pass


class StartupHang(Failure):
    """A Rust node never got through its start-up (known intermittent issue, see run.sh): exit code 3."""


def check(cond, msg):
    if not cond:
        raise Failure(msg)


class Procs:
    """The Rust node processes of one test; `stop()` SIGINTs them, then kills what is left."""

    def __init__(self, name: str):
        self.logdir = Path(os.environ.get("INTEROP_LOGS", ROOT / "out" / "interop" / f"{name}-d{os.environ['ROS_DOMAIN_ID']}"))
        self.logdir.mkdir(parents=True, exist_ok=True)
        self.procs = []  # (label, Popen, log path)

    def start(self, label: str, exe: str, *args: str):
        path = bin_dir() / exe
        check(path.exists(), f"{path} does not exist: build with `cargo build --release --workspace --bins`")
        log = self.logdir / f"{label}.log"
        f = open(log, "wb")
        env = dict(os.environ)
        common = COMMON if exe in SELECTION_EXES else []
        p = subprocess.Popen([str(path), *common, *args], stdout=f, stderr=subprocess.STDOUT, env=env,
                             cwd=ROOT, start_new_session=True)
        f.close()
        self.procs.append((label, p, log))
        return p

    def check_alive(self):
        for label, p, log in self.procs:
            if p.poll() is not None:
                raise Failure(f"{label} exited early with code {p.returncode} (log {log})")

    def stop(self, grace: float = 5.0):
        for _, p, _ in self.procs:
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace
        for _, p, _ in self.procs:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()

    def tails(self, lines: int = 15) -> str:
        out = []
        for label, p, log in self.procs:
            try:
                text = log.read_text(errors="replace").splitlines()[-lines:]
            except OSError:
                text = []
            out.append(f"--- {label} (exit {p.returncode}) {log}\n" + "\n".join(text))
        return "\n".join(out)


def start_system(procs: Procs, controllers=range(1, N_ROBOTS + 1), regions=range(1, N_REGIONS + 1),
                 sim=True, allocator=True, sim_args=("--mode", "realtime", "--duration-s", "60"), density_args=()):
    """The demo layout (launch_specs/demo.yaml) as separate processes, node names as the launch gives;
    `density_args` go to every density server."""
    if allocator:
        procs.start("task_allocator", "task_allocator")
    for j in regions:
        procs.start(f"density_server_{j}", "density_server", "--region", str(j), *density_args,
                    "--ros-args", "-r", f"__ns:=/region_{j}", "-r", "__node:=density_server")
    for i in controllers:
        procs.start(f"coverage_controller_{i}", "coverage_controller", "--robot", str(i))
    # Every node got through its start-up: its first info line after discovery is in its log.
    ready = {"task_allocator": f"region {N_REGIONS}/{N_REGIONS}:"} if allocator else {}
    ready.update({f"density_server_{j}": f"region {j}: serving robots" for j in regions})
    ready.update({f"coverage_controller_{i}": f"robot {i}: region" for i in controllers})
    wait_logs(procs, ready, 20)
    if sim:
        procs.start("swarm_sim", "swarm_sim", *sim_args)


def wait_logs(procs: Procs, lines: dict, timeout: float):
    """Wait until each node's log (label -> text) contains its line; StartupHang names the ones that don't."""
    logs = {label: log for label, _, log in procs.procs}
    deadline = time.monotonic() + timeout
    while True:
        missing = [label for label, text in lines.items() if text not in logs[label].read_text(errors="replace")]
        if not missing:
            return
        procs.check_alive()
        if time.monotonic() > deadline:
            e = StartupHang(f"no start-up line within {timeout:.0f} s from {missing} "
                            f"(expected {[lines[m] for m in missing]})")
            e.labels = missing
            raise e
        time.sleep(0.05)  # polling log files: no event to wait on


def spin_until(node, pred, timeout: float, procs: Procs = None, what: str = "condition", executor=None):
    """Spin `node` until `pred()` is true; Failure after `timeout` s (or when a node process dies).
    `executor`: the one to spin with, for a node of another rclpy Context than the default."""
    deadline = time.monotonic() + timeout
    while True:
        if pred():
            return
        if procs is not None:
            procs.check_alive()
        if time.monotonic() > deadline:
            raise Failure(f"timed out after {timeout:.0f} s waiting for {what() if callable(what) else what}")
        if node is None:
            time.sleep(0.05)  # polling a graph query: nothing to spin
        else:
            rclpy.spin_once(node, executor=executor, timeout_sec=0.05)


def run_test(name: str, body):
    """Run `body(node, procs)` with an rclpy node on this test's domain; clean up whatever happens."""
    t0 = time.monotonic()
    procs = Procs(name)
    rclpy.init()

    # A SIGTERM (e.g. run.sh's timeout) still stops the nodes (installed after rclpy.init, which
    # installs its own SIGTERM handler).
    def on_term(*_):
        raise KeyboardInterrupt("SIGTERM")
    signal.signal(signal.SIGTERM, on_term)
    node = rclpy.create_node(f"interop_{name}")
    ok = False
    code = 1
    try:
        body(node, procs)
        ok = True
    except StartupHang as e:
        code = 3
        print(f"FAIL {name}: start-up hang: {e}", file=sys.stderr)
        # Stacks of the stuck nodes for the bug report (gdb, if installed).
        for label, p, _ in procs.procs:
            if label in getattr(e, "labels", []) and p.poll() is None:
                out = procs.logdir / f"{label}.stacks.txt"
                try:
                    with open(out, "w") as f:
                        subprocess.run(["gdb", "-p", str(p.pid), "-batch", "-ex", "thread apply all bt"],
                                       stdout=f, stderr=subprocess.STDOUT, timeout=60)
                    print(f"  {label} (pid {p.pid}): thread stacks in {out}", file=sys.stderr)
                except (OSError, subprocess.TimeoutExpired) as g:
                    print(f"  {label} (pid {p.pid}): no stacks ({g})", file=sys.stderr)
    except Failure as e:
        print(f"FAIL {name}: {e}", file=sys.stderr)
    except BaseException:
        traceback.print_exc()
    finally:
        procs.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    dt = time.monotonic() - t0
    if ok:
        print(f"PASS {name} ({dt:.1f} s, ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']})")
        sys.exit(0)
    print(procs.tails(), file=sys.stderr)
    print(f"FAIL {name} ({dt:.1f} s, ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']})", file=sys.stderr)
    sys.exit(code)


def robot_bases():
    """Step-0 positions per robot (1-based) from `swarm allocate` (the sim starts robots at their bases)."""
    out = subprocess.run([str(bin_dir() / "swarm"), "allocate", *COMMON], capture_output=True, text=True,
                         cwd=ROOT, timeout=60, check=True).stdout
    bases = {}
    regions = {}
    for m in re.finditer(r"robot (\d+): base \(([-\d.]+), ([-\d.]+)\).*?→ Q(\d+)", out):
        bases[int(m[1])] = (float(m[2]), float(m[3]))
        regions[int(m[1])] = int(m[4])
    check(len(bases) == N_ROBOTS, f"could not parse the robots' bases from `swarm allocate`:\n{out}")
    return bases, regions
