#!/usr/bin/env python3
"""Write the REP-2011 type hashes (RIHS01) of every type coverage-msgs describes, computed by ROS's
own tools, not by the Rust code they check:

- the standard types (and the request and response types of the standard services): the hashes
  the Jazzy message packages (the wheels in .venv) ship in their share/<pkg>/{msg,srv}/<Type>.json,
  made by rosidl_generator_type_description at their build;
- the project's own msgs/msg/*.msg, and the copies under msgs/ros/ of packages no wheel here
  describes (crazyflie_interfaces' .msg/.srv, tf2_msgs): converted to .idl by rosidl_adapter and
  hashed by rosidl_generator_type_description, as `rosidl_generate_interfaces` would.

    .venv/bin/python tests/interop/type_hashes.py           # writes msgs/tests/golden/type_hashes.txt
    .venv/bin/python tests/interop/type_hashes.py --check   # verifies the committed file

One line per type: `<pkg>/msg/<Type> RIHS01_<hex>` (`<pkg>/srv/<Type>_Request`, `_Response`), sorted.
"""

import json
import sys
import sysconfig
import tempfile
from pathlib import Path

import rosidl_generator_type_description as gen
from rosidl_adapter.msg import convert_msg_to_idl
from rosidl_adapter.srv import convert_srv_to_idl
from rosidl_parser import definition
from rosidl_parser.parser import parse_idl_file

ROOT = Path(__file__).resolve().parents[2]
PKG = "coverage_swarm_msgs"
# Packages under msgs/ros/ whose definitions come from source trees, not from a Jazzy wheel with
# descriptions (Crazyswarm2's crazyflie_interfaces, and tf2_msgs from geometry2's jazzy branch):
# hashed from the copied .msg/.srv like the project's own.
FROM_SOURCE = ("crazyflie_interfaces", "tf2_msgs")
GOLDEN = ROOT / "msgs" / "tests" / "golden" / "type_hashes.txt"


def share_dir() -> Path:
    # The wheels install share/ beside the venv's lib/ (sys.prefix).
    return Path(sys.prefix) / "share"


def standard_hashes(names):
    out = {}
    for name in names:
        pkg, kind, typ = name.split("/")
        if kind == "srv":
            typ = typ.rsplit("_", 1)[0]
        js = json.loads((share_dir() / pkg / kind / f"{typ}.json").read_text())
        for h in js["type_hashes"]:
            if h["type_name"] == name:
                out[name] = h["hash_string"]
    return out


def rosidl_hashes(pkg, pkg_dir):
    """Hashes of the types of package `pkg` whose `msg/*.msg` and `srv/*.srv` are under `pkg_dir`,
    converted to .idl by rosidl_adapter and hashed by rosidl_generator_type_description (a service
    gives its `_Request` and `_Response`), as `rosidl_generate_interfaces` would."""
    lookup = {}
    individual = {}
    with tempfile.TemporaryDirectory() as tmp:
        files = sorted(pkg_dir.glob("msg/*.msg")) + sorted(pkg_dir.glob("srv/*.srv"))
        for f in files:
            convert = convert_msg_to_idl if f.suffix == ".msg" else convert_srv_to_idl
            idl = convert(pkg_dir, pkg, Path(f.parent.name) / f.name, Path(tmp))
            idl_path = Path(idl) if not isinstance(idl, Path) else idl
            locator = definition.IdlLocator(Path(tmp), idl_path.relative_to(tmp))
            for el in parse_idl_file(locator).content.elements:
                if isinstance(el, definition.Message):
                    gen.add_msg(el, individual)
                elif isinstance(el, definition.Service):
                    gen.add_msg(el.request_message, individual)
                    gen.add_msg(el.response_message, individual)
    for key, val in individual.items():
        lookup[key] = gen.serialize_individual_type_description(val.namespaced_type, val.members)
    # The standard types they reference, from the packages' own descriptions.
    pending = [f["type"]["nested_type_name"] for d in lookup.values() for f in d["fields"]]
    while pending:
        n = pending.pop()
        if not n or n in lookup:
            continue
        dep, _, typ = n.split("/")
        js = json.loads((share_dir() / dep / "msg" / f"{typ}.json").read_text())["type_description_msg"]
        for d in [js["type_description"]] + js["referenced_type_descriptions"]:
            if d["type_name"] not in lookup:
                lookup[d["type_name"]] = d
    return {k: gen.calculate_type_hash(gen.extract_full_type_description(k, lookup)) for k in individual}


def main():
    ros = ROOT / "msgs" / "ros"
    std = sorted(
        f"{p.parent.parent.name}/msg/{p.stem}"
        for p in ros.glob("*/msg/*.msg") if p.parent.parent.name not in FROM_SOURCE
    ) + sorted(
        f"{p.parent.parent.name}/srv/{p.stem}{part}"
        for p in ros.glob("*/srv/*.srv") if p.parent.parent.name not in FROM_SOURCE
        for part in ("_Request", "_Response")
    )
    hashes = standard_hashes(std)
    missing = [n for n in std if n not in hashes]
    assert not missing, f"no hash in the Jazzy packages for {missing}"
    hashes.update(rosidl_hashes(PKG, ROOT / "msgs"))
    for pkg in FROM_SOURCE:
        hashes.update(rosidl_hashes(pkg, ros / pkg))
    text = "".join(f"{k} {v}\n" for k, v in sorted(hashes.items()))
    if "--check" in sys.argv:
        old = GOLDEN.read_text()
        if old != text:
            sys.exit(f"{GOLDEN} differs from the hashes ROS's tools compute:\n{text}")
        print(f"{GOLDEN}: {len(hashes)} hashes agree")
    else:
        GOLDEN.write_text(text)
        print(f"wrote {len(hashes)} hashes to {GOLDEN}")


if __name__ == "__main__":
    main()
