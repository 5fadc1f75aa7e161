#!/usr/bin/env python3
"""scripts/record_run.py and scripts/monitor.py against the running demo system: both write their files
with rows for every robot (the recorder's stamps are steps, the monitor's speeds are within the box)."""
import csv
import math
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (DT, MAX_SPEED, N_ROBOTS, ROOT, STREAM_QOS, check, run_test, spin_until,  # noqa: E402
                    start_system)
from geometry_msgs.msg import PoseStamped  # noqa: E402


def body(node, procs):
    seen = []
    start_system(procs)
    node.create_subscription(PoseStamped, f"/robot_{N_ROBOTS}/pose", lambda m: seen.append(m), STREAM_QOS)
    # Start the tools once the sim is stepping (its poses arrive here).
    spin_until(node, lambda: len(seen) >= 10, 40, procs, f"/robot_{N_ROBOTS}/pose from the running system")
    tmp = Path(tempfile.mkdtemp(prefix="interop-tools-"))
    py = sys.executable
    rec = subprocess.Popen([py, str(ROOT / "scripts/record_run.py"), "--duration", "4", "--out", str(tmp / "poses.csv")],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    mon = subprocess.run([py, str(ROOT / "scripts/monitor.py"), "--duration", "4", "--out", str(tmp / "monitor")],
                         capture_output=True, text=True, timeout=60)
    rec_out = rec.communicate(timeout=60)[0]
    check(rec.returncode == 0, f"record_run.py exited {rec.returncode}:\n{rec_out}")
    check(mon.returncode == 0, f"monitor.py exited {mon.returncode}:\n{mon.stdout}\n{mon.stderr}")
    procs.check_alive()

    with open(tmp / "poses.csv") as f:
        rows = list(csv.DictReader(f))
    robots = {int(r["robot"]) for r in rows}
    check(robots == set(range(1, N_ROBOTS + 1)), f"record_run.py recorded robots {sorted(robots)}; its log:\n{rec_out}")
    check(len(rows) >= N_ROBOTS * 50, f"record_run.py recorded only {len(rows)} poses in 4 s")
    for r in rows:
        k = float(r["t"]) / DT
        check(abs(k - round(k)) < 1e-6, f"record_run.py: t = {r['t']} is not a step")
        check(math.isfinite(float(r["x"])) and math.isfinite(float(r["y"])), f"record_run.py: {r}")

    with open(tmp / "monitor.csv") as f:
        mrows = list(csv.DictReader(f))
    check({int(r["robot"]) for r in mrows} == set(range(1, N_ROBOTS + 1)), "monitor.py CSV lacks robots")
    v = [float(r["speed_mps"]) for r in mrows]
    check(max(v) <= MAX_SPEED * math.sqrt(2) + 1e-6 and max(v) > 0, f"monitor.py speeds {min(v)}..{max(v)}")
    with open(tmp / "poses-zeta.csv") as f:
        zrows = list(csv.DictReader(f))
    check({r["region"] for r in zrows} >= {"total", "1", "2", "3"}, f"record_run.py ζ regions {zrows[:4]}")
    check(all(0.0 <= float(r["zeta"]) <= 1.0 for r in zrows), "record_run.py ζ outside [0, 1]")
    with open(tmp / "monitor-zeta.csv") as f:
        mz = list(csv.DictReader(f))
    total = [float(r["zeta"]) for r in mz if r["region"] == "total"]
    check(len(total) >= 4 and all(0.0 < z <= 1.0 for z in total), f"monitor.py ζ samples {total}")
    check(sorted(float(r["sim_s"]) for r in mz) == [float(r["sim_s"]) for r in mz], "monitor ζ rows in sim order")
    with open(tmp / "monitor-health.csv") as f:
        mh = list(csv.DictReader(f))
    check({int(r["robot"]) for r in mh} == set(range(1, N_ROBOTS + 1)), "monitor.py health CSV lacks robots")
    check(all(r["level"] in ("OK", "WARN") and int(r["qp_fallbacks"]) >= 0 and int(r["clamped"]) >= 0
              and int(r["qp_solves"]) >= 0 for r in mh), f"monitor.py health rows {mh[:2]}")
    check(max(int(r["qp_solves"]) for r in mh) > 0, "the controllers' QP counts never reached /diagnostics")
    check("ζ 0." in mon.stdout and "fb " in mon.stdout, f"monitor.py printed no ζ / fallback counts:\n{mon.stdout}")
    # The project's own messages (run.sh sources the built coverage_swarm_msgs): region and controller statuses.
    with open(tmp / "monitor-regions.csv") as f:
        mr = list(csv.DictReader(f))
    check({int(r["region"]) for r in mr} == {1, 2, 3}, f"monitor.py region statuses of regions {sorted({r['region'] for r in mr})}")
    check(all(0.0 <= float(r["coverage_ratio"]) <= 1.0 and float(r["model_integral"]) > 0 for r in mr),
          f"monitor.py region statuses {mr[:2]}")
    check(all(abs(float(r["sim_s"]) - int(r["step"]) * DT) < 1e-6 for r in mr), "region status stamps are not step·dt")
    with open(tmp / "monitor-controllers.csv") as f:
        mc = list(csv.DictReader(f))
    check({int(r["robot"]) for r in mc} == set(range(1, N_ROBOTS + 1)), "monitor.py controller statuses lack robots")
    check(max(int(r["qp_solves"]) for r in mc) > 0 and all(int(r["qp_fallbacks"]) >= 0 for r in mc),
          f"monitor.py controller statuses {mc[:2]}")
    for i in range(1, N_ROBOTS + 1):
        steps = [int(r["step"]) for r in mc if int(r["robot"]) == i]
        # A controller reports on a change and at least every 50 steps.
        gaps = [b - a for a, b in zip(steps, steps[1:])]
        check(steps == sorted(steps) and len(set(steps)) >= 3 and max(gaps, default=0) <= 50,
              f"robot {i}: controller status steps {steps[:10]}")
    png = (tmp / "monitor.png").read_bytes()
    check(png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000, "monitor.py did not write a PNG plot")
    check("m/s" in mon.stdout and "sim" in mon.stdout, f"monitor.py printed no live line:\n{mon.stdout}")
    print(f"record_run.py: {len(rows)} poses; monitor.py: {len(mrows)} speed samples, PNG {len(png)} B ({tmp})")


if __name__ == "__main__":
    run_test("tools", body)
