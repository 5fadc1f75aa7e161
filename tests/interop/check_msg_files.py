#!/usr/bin/env python3
"""Parse msgs/msg/*.msg with ROS's own rosidl parser (rosidl_adapter, from the rclpy wheels) and, with
--idl, convert them to .idl as `rosidl_generate_interfaces` would. Prints each message's fields.

    .venv/bin/python tests/interop/check_msg_files.py [--idl]
"""

import sys
import tempfile
from pathlib import Path

from rosidl_adapter.parser import parse_message_file

ROOT = Path(__file__).resolve().parents[2]
PKG = "coverage_swarm_msgs"


def main():
    files = sorted((ROOT / "msgs" / "msg").glob("*.msg"))
    assert files, "no .msg files"
    for f in files:
        spec = parse_message_file(PKG, str(f))
        print(f"{PKG}/msg/{spec.base_type.type}")
        for field in spec.fields:
            print(f"  {field.type} {field.name}")
    if "--idl" in sys.argv:
        from rosidl_adapter.msg import convert_msg_to_idl

        with tempfile.TemporaryDirectory() as out:
            for f in files:
                idl = convert_msg_to_idl(f.parent.parent, PKG, Path("msg") / f.name, Path(out))
                print(idl.read_text() if hasattr(idl, "read_text") else idl)


if __name__ == "__main__":
    main()
