#!/usr/bin/env python3
"""The project's own messages in rclpy, with the classes rosidl generated from msgs/msg/*.msg
(scripts/build-msgs.sh; run.sh builds the package and sources its setup.sh):

(a) the ament index lists coverage_swarm_msgs and its four messages, with the .msg texts of msgs/msg
    (what `ros2 interface list` and `ros2 interface show` read);
(b) RegionAssignment, DensityPatch, RegionStatus and ControllerStatus published by the Rust side
    (the msgs_probe example: the plan's assignments as task_allocator makes them, step 0 of region 1's
    density server from its own core, and samples with edge values in every field) on the project's
    topics arrive in rclpy equal, field by field and bit for bit, to what the probe printed it sent;
(c) the probe's endpoints advertise the type hashes rclpy's own endpoints of these types advertise.
"""
import json
import math
import struct
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (COMMON, N_REGIONS, ROOT, STREAM_QOS, Failure, bin_dir, check, run_test,  # noqa: E402
                    spin_until)
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

PKG = "coverage_swarm_msgs"
TYPES = ["RegionAssignment", "DensityPatch", "RegionStatus", "ControllerStatus"]
try:
    from coverage_swarm_msgs.msg import ControllerStatus, DensityPatch, RegionAssignment, RegionStatus  # noqa: E402
except ImportError as e:
    sys.exit(f"FAIL own_msgs: {e}: build the package and source it first: "
             f"bash scripts/build-msgs.sh PREFIX && . PREFIX/setup.sh (tests/interop/run.sh does)")

# The assignments' QoS (nodes/src/qos.rs latched(ℓ)): reliable, transient local, one sample per region.
LATCHED_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST, depth=N_REGIONS)


def plain(v):
    """An rclpy message as JSON-like values: messages as dicts in field order, sequences as lists."""
    if hasattr(v, "get_fields_and_field_types"):
        return {f: plain(getattr(v, f)) for f in v.get_fields_and_field_types()}
    if isinstance(v, (str, bytes, bool, int, float)):
        return v
    return [plain(x) for x in v]  # list, array.array, numpy array


def bits(x: float) -> bytes:
    return struct.pack("<d", x)


def diff(sent, got, path="") -> str:
    """The first difference between what the probe printed (JSON) and what rclpy received, or ''."""
    if isinstance(sent, dict):
        if not isinstance(got, dict) or list(sent) != list(got):
            return f"{path or '.'}: fields {list(got) if isinstance(got, dict) else type(got)}, sent {list(sent)}"
        return next((d for k in sent if (d := diff(sent[k], got[k], f"{path}.{k}"))), "")
    if isinstance(sent, list):
        if not isinstance(got, list) or len(sent) != len(got):
            return f"{path}: {len(got) if isinstance(got, list) else got!r} elements, sent {len(sent)}"
        return next((d for i, (a, b) in enumerate(zip(sent, got)) if (d := diff(a, b, f"{path}[{i}]"))), "")
    if sent is None:  # serde_json writes NaN as null
        return "" if isinstance(got, float) and math.isnan(got) else f"{path}: {got!r}, sent NaN"
    if isinstance(sent, float):
        return "" if isinstance(got, float) and bits(got) == bits(sent) else f"{path}: {got!r}, sent {sent!r}"
    return "" if type(got) is type(sent) and got == sent else f"{path}: {got!r}, sent {sent!r}"


def check_ament_index():
    from ament_index_python import get_resource, get_resources
    check(PKG in get_resources("rosidl_interfaces"), f"{PKG} is not in the ament index (AMENT_PREFIX_PATH)")
    content, prefix = get_resource("rosidl_interfaces", PKG)
    listed = content.split()
    for t in TYPES:
        check(f"msg/{t}.msg" in listed and f"msg/{t}.idl" in listed, f"{PKG}'s index entry lacks {t}: {listed}")
        installed = (Path(prefix) / "share" / PKG / "msg" / f"{t}.msg").read_text()
        check(installed == (ROOT / "msgs" / "msg" / f"{t}.msg").read_text(),
              f"{prefix}/share/{PKG}/msg/{t}.msg differs from msgs/msg/{t}.msg: rebuild with scripts/build-msgs.sh")
    print(f"ament index: {PKG} in {prefix} with {', '.join(TYPES)}")


def body(node, procs):
    check_ament_index()
    got = {}  # topic -> [plain message]
    classes = {"/swarm/region_assignments": RegionAssignment, "/region_1/status": RegionStatus,
               "/robot_1/controller_status": ControllerStatus}

    def subscribe(topic, cls, qos):
        got.setdefault(topic, [])
        node.create_subscription(cls, topic, lambda m: got[topic].append(plain(m)), qos)

    subscribe("/swarm/region_assignments", RegionAssignment, LATCHED_QOS)
    subscribe("/region_1/status", RegionStatus, STREAM_QOS)
    subscribe("/robot_1/controller_status", ControllerStatus, STREAM_QOS)
    # Patches: every robot's topic (the probe sends two, for robots it picks from the plan).
    for i in range(1, 7):
        classes[f"/robot_{i}/density_patch"] = DensityPatch
        subscribe(f"/robot_{i}/density_patch", DensityPatch, STREAM_QOS)
    # The probe's stdout is its log; it waits for these subscriptions before each stream sample.
    procs.start("msgs_probe", "examples/msgs_probe", *COMMON)
    log = procs.procs[-1][2]

    def sent():
        lines = log.read_text(errors="replace").splitlines()
        return ["published all" in lines, [ln.split(" ", 2)[1:] for ln in lines if ln.startswith("published /")]]

    def complete():
        done, lines = sent()
        return done and all(len(got[t]) >= sum(1 for s, _ in lines if s == t) for t in {s for s, _ in lines})

    spin_until(node, complete, 60, procs,
               lambda: f"the probe's samples (it printed {len(sent()[1])} of them, done: {sent()[0]}; "
                       f"received { {t: len(v) for t, v in got.items() if v} })")
    _, lines = sent()
    per_topic = {}
    for topic, js in lines:
        check(topic in classes, f"the probe published on {topic}, which this test does not subscribe")
        per_topic.setdefault(topic, []).append(json.loads(js))
    check(sorted(set(per_topic) & set(classes)) == sorted(per_topic), f"probe topics {sorted(per_topic)}")
    check(len(per_topic["/swarm/region_assignments"]) == N_REGIONS, "the probe did not publish ℓ assignments")
    check(sum(1 for t in per_topic if t.endswith("/density_patch")) == 2, "the probe did not publish two patches")
    for topic, samples in sorted(per_topic.items()):
        rx = got[topic]
        check(len(rx) == len(samples), f"{topic}: received {len(rx)} samples, the probe sent {len(samples)}")
        for s, r in zip(samples, rx):
            d = diff(s, r)
            if d:
                raise Failure(f"{topic} [{classes[topic].__name__}]: received differs from what Rust sent: {d}")
    a = per_topic["/swarm/region_assignments"]
    fields = sum(len(classes[t].get_fields_and_field_types()) * len(v) for t, v in per_topic.items())
    print(f"received {sum(len(v) for v in per_topic.values())} samples on {len(per_topic)} topics equal to what "
          f"Rust sent ({fields} top-level fields; assignments of regions {[x['region_index'] for x in a]}, "
          f"{sum(len(x['grid_centres']) for x in a)} grid centres; patches of "
          f"{[len(v[0]['values']) for t, v in sorted(per_topic.items()) if t.endswith('density_patch')]} cells)")

    # Type hashes: the probe's publishers advertise what rclpy's own subscriptions of the type do.
    for topic in per_topic:
        infos = {(i.node_name, str(i.topic_type_hash)) for i in node.get_publishers_info_by_topic(topic)}
        mine = {str(i.topic_type_hash) for i in node.get_subscriptions_info_by_topic(topic)
                if i.node_name.startswith("interop_")}
        check(len(mine) == 1 and all(n != "msgs_probe" or h in mine for n, h in infos)
              and any(n == "msgs_probe" for n, _ in infos),
              f"{topic}: probe publishers {infos}, rclpy's own subscription hash {mine}")
    print("type hashes: the probe's publishers advertise rclpy's hashes of the four types")


if __name__ == "__main__":
    if not (bin_dir() / "examples" / "msgs_probe").exists():
        sys.exit(f"FAIL own_msgs: {bin_dir() / 'examples' / 'msgs_probe'} does not exist: "
                 "cargo build --release --workspace --example msgs_probe")
    run_test("own_msgs", body)
