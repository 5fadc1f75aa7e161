#!/usr/bin/env python3
"""Write golden CDR bytes for the standard ROS 2 messages coverage-msgs mirrors.

The bytes come from rclpy (`rclpy.serialization.serialize_message`, i.e. rmw_fastrtps_cpp / Fast CDR),
not from the Rust code they are used to check.

Usage (from the repository root, with the project venv described in msgs/README.md):

    .venv/bin/python tests/interop/make_golden.py            # writes msgs/tests/golden/*
    .venv/bin/python tests/interop/make_golden.py --check    # verifies the committed files

For every message it writes
  msgs/tests/golden/<package>__<Type>[__<variant>].hex   the serialized bytes as hex, one line, including
                                                          the 4-byte encapsulation header (00 01 00 00 = CDR_LE)
  msgs/tests/golden/<package>__<Type>[__<variant>].json  {"type": "...", "values": {...}, "padding": [...]}
                                                          values: the message as plain JSON, field names as in .msg
                                                          padding: byte offsets (into the .hex bytes) that are
                                                          alignment padding

Why "padding": Fast CDR does not initialise alignment padding, so rclpy's bytes normally carry whatever
was in the malloc'd buffer there (seen: `b869f5dd` after a 5-character frame_id). To get reproducible
files the messages are serialized in a child process run with MALLOC_MMAP_THRESHOLD_=0, where every
malloc is a fresh zero-filled mmap: the .hex files are those bytes, unmodified. To find out where the
padding is (without a CDR model of our own), the same messages are serialized again in child processes
whose heap memory is recycled and pre-filled by glibc (MALLOC_PERTURB_=0x11/0x22/0x44); any byte that
differs from the clean run is a byte Fast CDR never wrote. Those offsets are listed under "padding" (the
clean run must have 00 there). The list can miss a padding byte whose garbage happened to be the same in
every run (typically 00 from a pointer's high bytes); it never lists a byte Fast CDR wrote.

Values are chosen to be exactly representable (dyadic fractions or short decimals) so that the JSON
round trip Python float -> text -> serde_json f64/f32 is exact.
"""

import array
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "msgs" / "tests" / "golden"
FILLS = (0x11, 0x22, 0x44)


def build_messages():
    """Return a list of (file_stem, ros_type_name, message)."""
    from builtin_interfaces.msg import Duration, Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import (
        Point,
        Point32,
        Polygon,
        PolygonStamped,
        Pose,
        PoseArray,
        PoseStamped,
        Quaternion,
        Twist,
        TwistStamped,
        Vector3,
    )
    from nav_msgs.msg import MapMetaData, OccupancyGrid
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import BatteryState, CompressedImage
    from geometry_msgs.msg import Transform, TransformStamped
    from std_msgs.msg import ColorRGBA, Header
    from std_srvs.srv import Empty, SetBool, Trigger
    from visualization_msgs.msg import Marker, MarkerArray, MeshFile, UVCoordinate

    def time(sec, nanosec):
        return Time(sec=sec, nanosec=nanosec)

    def header(sec, nanosec, frame_id):
        return Header(stamp=time(sec, nanosec), frame_id=frame_id)

    def point(x, y, z):
        return Point(x=x, y=y, z=z)

    def quat(x, y, z, w):
        return Quaternion(x=x, y=y, z=z, w=w)

    def pose(p, q):
        return Pose(position=p, orientation=q)

    def vec(x, y, z):
        return Vector3(x=x, y=y, z=z)

    def color(r, g, b, a):
        return ColorRGBA(r=r, g=g, b=b, a=a)

    out = []

    def add(msg, variant=None):
        cls = type(msg)
        # `geometry_msgs.msg._pose`, `std_srvs.srv._trigger` (class `Trigger_Request`).
        pkg, kind = cls.__module__.split(".")[:2]
        stem = f"{pkg}__{cls.__name__}" + (f"__{variant}" if variant else "")
        out.append((stem, f"{pkg}/{kind}/{cls.__name__}", msg))

    add(time(-123456, 999_999_999))
    add(Duration(sec=-2, nanosec=500_000_000))
    # frame_id of 5 characters: 4 (length) + 5 + 1 (NUL) = 10 bytes after the 8-byte stamp.
    add(header(-7, 123, "map_5"))
    add(header(0, 0, ""), "empty_frame")
    add(color(0.25, -0.5, 1.0, 0.75))
    add(point(-1.5, 2250.0, -0.001))
    add(Point32(x=0.5, y=-1.25, z=3.0))
    add(quat(0.125, -0.25, 0.5, 0.8125))
    add(pose(point(1.0, -2.0, 3.5), quat(0.0, 0.0, -0.6, 0.8)))
    # Header ends at offset 18 of the payload (8 + 4 + 6): 6 padding bytes before the first float64.
    add(PoseStamped(header=header(1_700_000_000, 5, "abcde"), pose=pose(point(-3.25, 4.5, 0.0), quat(0.0, 0.0, 0.6, 0.8))))
    # 'world' frame_id: header ends at 18, 2 padding bytes before the u32 count (20..24); the float64s start at 24.
    add(PoseArray(header=header(2, 20_000_000, "world"), poses=[pose(point(1.5, -0.25, 0.0), quat(0.0, 0.0, 0.0, 1.0)), pose(point(-7.0, 19.125, 0.5), quat(0.0, 0.0, 0.6, 0.8))]))
    add(PoseArray(header=header(0, 0, ""), poses=[]), "empty")
    add(vec(-0.1, 0.2, -3.0))
    add(Twist(linear=vec(0.3, -0.4, 0.0), angular=vec(0.0, 0.0, -1.75)))
    # 12-character frame_id: header ends at offset 25, 7 padding bytes.
    add(TwistStamped(header=header(12, 345_678, "robot_3/base"), twist=Twist(linear=vec(1.5, 0.0, 0.0), angular=vec(0.0, 0.0, 0.25))))
    add(Polygon(points=[Point32(x=0.0, y=0.0, z=0.0), Point32(x=2.5, y=-0.5, z=0.0), Point32(x=1.0, y=1.75, z=-4.0)]))
    add(Polygon(points=[]), "empty")
    # 2-character frame_id: header ends at 15, 1 padding byte before the u32 sequence length.
    add(PolygonStamped(header=header(-1, 1, "r2"), polygon=Polygon(points=[Point32(x=-8.0, y=0.125, z=2.0), Point32(x=16.0, y=-0.375, z=0.0)])))
    add(Clock(clock=time(1_700_000_000, 42)))
    # Time(8) float32(4) uint32 uint32 -> 20, then 4 padding bytes before Pose's float64s.
    info = MapMetaData(map_load_time=time(99, 1000), resolution=0.125, width=7, height=3, origin=pose(point(-10.0, -5.5, 0.0), quat(0.0, 0.0, 0.0, 1.0)))
    add(info)
    grid_data = [-1, 0, 100, 50, -1, 1, 2, 3, 4, 5, 6, 7, 8, 9, -128, 127, 0, 0, -1, 99, 42]
    add(OccupancyGrid(header=header(3, 4, "map"), info=info, data=grid_data))
    add(UVCoordinate(u=0.5, v=-0.25))
    add(MeshFile(filename="m.dae", data=[9, 8, 7, 6, 5]))
    add(CompressedImage(header=header(5, 6, "cam"), format="png", data=[1, 2, 3]))
    # 7-character frame_id: header ends at 20; seven float32, three uint8 and a bool end at 52; the
    # cell_voltage length is 4-aligned (52), its floats follow.
    add(BatteryState(header=header(30, 40, "robot_1"), voltage=12.5, temperature=25.0, current=-1.5, charge=0.25,
                     capacity=0.5, design_capacity=0.5, percentage=0.5,
                     power_supply_status=BatteryState.POWER_SUPPLY_STATUS_DISCHARGING,
                     power_supply_health=BatteryState.POWER_SUPPLY_HEALTH_GOOD,
                     power_supply_technology=BatteryState.POWER_SUPPLY_TECHNOLOGY_LIPO, present=True,
                     cell_voltage=[4.25, 4.125, 4.0], cell_temperature=[], location="base_1", serial_number="sim"))

    strip = Marker(
        header=header(10, 20, "world"),
        ns="cov",
        id=-4,
        type=Marker.LINE_STRIP,
        action=Marker.ADD,
        pose=pose(point(0.5, -0.5, 0.0), quat(0.0, 0.0, 0.0, 1.0)),
        scale=vec(0.05, 0.0, 0.0),
        color=color(1.0, 0.5, 0.0, 0.75),
        lifetime=Duration(sec=1, nanosec=500_000_000),
        frame_locked=True,
        points=[point(0.0, 0.0, 0.0), point(1.5, -2.5, 0.25)],
        colors=[color(0.0, 1.0, 0.0, 1.0)],
        texture_resource="tex://a",
        texture=CompressedImage(header=header(1, 2, "c"), format="jpeg", data=[255, 0, 7]),
        uv_coordinates=[UVCoordinate(u=0.25, v=0.75)],
        text="hello",
        mesh_resource="",
        mesh_file=MeshFile(filename="m.stl", data=[1]),
        mesh_use_embedded_materials=True,
    )
    add(strip)
    text = Marker(
        header=header(-3, 9, "map"),
        ns="region_status",
        id=7,
        type=Marker.TEXT_VIEW_FACING,
        action=Marker.MODIFY,
        pose=pose(point(2.0, 3.0, 1.0), quat(0.0, 0.0, 0.0, 1.0)),
        scale=vec(0.0, 0.0, 0.3),
        color=color(1.0, 1.0, 1.0, 1.0),
        lifetime=Duration(sec=0, nanosec=0),
        frame_locked=False,
        text="coverage 0.93",
    )
    add(text, "text")
    delete_all = Marker(header=header(0, 0, ""), ns="", id=0, type=Marker.ARROW, action=Marker.DELETEALL)
    add(MarkerArray(markers=[delete_all, strip, text]))
    add(MarkerArray(markers=[]), "empty")
    add(KeyValue(key="zeta", value="0.4375"))
    warn = DiagnosticStatus(level=DiagnosticStatus.WARN, name="coverage_swarm: robot_3", message="stale input",
                            hardware_id="robot_3", values=[KeyValue(key="speed_mps", value="0.5"),
                                                           KeyValue(key="qp_fallbacks", value="2")])
    add(warn)
    add(DiagnosticArray(header=header(4, 20_000_000, "world"),
                        status=[DiagnosticStatus(level=DiagnosticStatus.OK, name="a", message="", hardware_id="",
                                                 values=[]), warn]))
    add(DiagnosticArray(header=header(0, 0, ""), status=[]), "empty")
    tf = Transform(translation=vec(1.5, -0.25, 3.0), rotation=quat(0.0, 0.0, 0.6, 0.8))
    add(tf)
    # 'world' header ends at 18: 2 padding bytes before the child_frame_id length; "cf231" ends at 30,
    # 2 padding bytes before the float64s at 32.
    add(TransformStamped(header=header(7, 8, "world"), child_frame_id="cf231", transform=tf))
    # Requests and responses without fields: rosidl's one uint8 member (0); Fast CDR pads a payload
    # shorter than 4 bytes to 4.
    add(Empty.Request())
    add(Empty.Response())
    add(Trigger.Request())
    add(Trigger.Response(success=True, message="armed"))
    add(SetBool.Request(data=True))
    add(SetBool.Response(success=False, message="motors locked"))
    return out


def to_plain(value):
    """Message -> JSON-compatible value, field names as in the .msg."""
    if hasattr(value, "get_fields_and_field_types"):
        # An `octet` field (`byte` in .msg) is a 1-byte `bytes` in rclpy: a number in JSON.
        return {name: getattr(value, name)[0] if t == "octet" else to_plain(getattr(value, name))
                for name, t in value.get_fields_and_field_types().items()}
    if isinstance(value, (list, tuple, array.array)):
        return [to_plain(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if hasattr(value, "tolist"):  # numpy arrays / scalars
        return to_plain(value.tolist())
    return value


def worker():
    from rclpy.serialization import serialize_message

    result = {}
    for stem, type_name, msg in build_messages():
        result[stem] = {"type": type_name, "hex": serialize_message(msg).hex(), "values": to_plain(msg)}
    json.dump(result, sys.stdout)


def run_worker(env_extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    env.update(env_extra)
    out = subprocess.run([sys.executable, __file__, "--worker"], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def versions():
    import importlib.metadata as md

    names = ["ros-rclpy", "ros-rmw-fastrtps-cpp", "ros-fastcdr", "ros-builtin-interfaces",
             "ros-std-msgs", "ros-geometry-msgs", "ros-rosgraph-msgs", "ros-nav-msgs", "ros-sensor-msgs",
             "ros-visualization-msgs", "ros-diagnostic-msgs", "ros-std-srvs"]
    # Fast DDS is `ros-fastdds` in the newer distributions' wheels, `ros-fastrtps` in Jazzy's.
    installed = {d.metadata["Name"] for d in md.distributions()}
    names.insert(3, "ros-fastdds" if "ros-fastdds" in installed else "ros-fastrtps")
    return {n: md.version(n) for n in names}


def golden_files():
    # Run A: every malloc is a fresh (zeroed) mmap, so padding Fast CDR skips reads as 00.
    clean_run = run_worker({"MALLOC_MMAP_THRESHOLD_": "0"})
    # Runs B..: recycled heap memory pre-filled by glibc; padding shows up as bytes that differ from run A.
    dirty_runs = [run_worker({"MALLOC_PERTURB_": str(f)}) for f in FILLS]
    files = {}
    for stem, first in clean_run.items():
        a = bytes.fromhex(first["hex"])
        padding = set()
        for run in dirty_runs:
            b = bytes.fromhex(run[stem]["hex"])
            assert len(a) == len(b), stem
            assert first["values"] == run[stem]["values"], stem
            padding.update(i for i, (x, y) in enumerate(zip(a, b)) if x != y)
        padding = sorted(padding)
        assert all(a[i] == 0 for i in padding), f"{stem}: clean run has non-zero bytes where other runs differ"
        assert a[:4] == b"\x00\x01\x00\x00", f"{stem}: unexpected encapsulation header {a[:4].hex()}"
        meta = {"type": first["type"], "values": first["values"], "padding": padding}
        files[stem + ".hex"] = a.hex() + "\n"
        files[stem + ".json"] = json.dumps(meta, indent=1) + "\n"
    files["VERSIONS.json"] = json.dumps(versions(), indent=1) + "\n"
    return files


def main():
    if "--worker" in sys.argv:
        worker()
        return
    files = golden_files()
    if "--check" in sys.argv:
        bad = [n for n, text in files.items() if not (GOLDEN / n).exists() or (GOLDEN / n).read_text() != text]
        if bad:
            sys.exit(f"golden files differ from a fresh rclpy run: {bad}")
        print(f"{len(files)} golden files match")
        return
    GOLDEN.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (GOLDEN / name).write_text(text)
    print(f"wrote {len(files)} files to {GOLDEN}")


if __name__ == "__main__":
    main()
