#!/usr/bin/env python3
"""The REP-2011 type hashes coverage-msgs advertises for Crazyswarm2's types equal the ones rosidl
wrote when it built crazyflie_interfaces and tf2_msgs for crazyflie_sim
(scripts/setup-crazyswarm2-sim.sh): share/<pkg>/{msg,srv}/<Type>.json of that install.

  check_hashes.py INSTALL_PREFIX        # e.g. ~/.cache/coverage-swarm/cf-sim/install
"""
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "msgs" / "tests" / "golden" / "type_hashes.txt"


def main():
    share = Path(sys.argv[1]) / "share"
    gold = dict(line.split() for line in GOLDEN.read_text().splitlines() if line.strip())
    ours = {k: v for k, v in gold.items() if k.split("/")[0] in ("crazyflie_interfaces", "tf2_msgs")}
    seen = 0
    for name, want in sorted(ours.items()):
        pkg, kind, typ = name.split("/")
        base = typ.rsplit("_", 1)[0] if kind == "srv" else typ
        js = json.loads((share / pkg / kind / f"{base}.json").read_text())
        got = {h["type_name"]: h["hash_string"] for h in js["type_hashes"]}
        if got.get(name) != want:
            print(f"{name}: coverage-msgs {want}, rosidl {got.get(name)}")
            sys.exit(1)
        seen += 1
    if seen == 0:
        print("no Crazyswarm2 type in the golden file")
        sys.exit(1)
    print(f"{seen} Crazyswarm2 type hashes equal rosidl's build of the packages")


if __name__ == "__main__":
    main()
