#!/usr/bin/env python3
"""(f) What RViz would get: rclpy subscribes /swarm/markers (swarm_viz) and every /region_J/density_grid
(density servers) of the running demo system and decodes them.

Expected values come from `swarm allocate --json` (hulls, centroids, radii, grids), not from the nodes:
one closed hull per region (its vertices + the first again), one centroid per region at the
assignment's centroid, one robot / sensing circle (radius R_i around the robot) / Voronoi cell (inside
its region) / trajectory per robot, frame `world`; grids of width × height = len(data) at 0.125 m
(config/paper.yaml) whose raster covers the region and whose inside cells fill its hull, values in
{-1} ∪ [0, 100], and φ decaying where the robots are. Also checks that config/coverage_swarm.rviz shows
exactly these topics.
"""
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (COMMON, N_REGIONS, N_ROBOTS, ROOT, bin_dir, check, run_test, spin_until,  # noqa: E402
                    start_system, stamp_ns, wait_logs)
import rclpy  # noqa: E402
from nav_msgs.msg import OccupancyGrid  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

RES = 0.125  # config/paper.yaml density.resolution_m
FIELD_MIN = -0.5
# What RViz's MarkerArray and Map displays subscribe with (config/coverage_swarm.rviz).
MARKER_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                        history=HistoryPolicy.KEEP_LAST, depth=5)
GRID_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      history=HistoryPolicy.KEEP_LAST, depth=1)


def allocation():
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "alloc.json"
        subprocess.run([str(bin_dir() / "swarm"), "allocate", *COMMON, "--json", str(path)], cwd=ROOT,
                       capture_output=True, timeout=60, check=True)
        return json.loads(path.read_text())


def inside(hull, x, y, tol=1e-6):
    """Point in a CCW convex polygon (boundary included)."""
    n = len(hull)
    for i in range(n):
        (ax, ay), (bx, by) = hull[i], hull[(i + 1) % n]
        if (bx - ax) * (y - ay) - (by - ay) * (x - ax) < -tol:
            return False
    return True


def check_rviz_config():
    cfg = yaml.safe_load((ROOT / "config/coverage_swarm.rviz").read_text())
    vm = cfg["Visualization Manager"]
    check(vm["Global Options"]["Fixed Frame"] == "world", "coverage_swarm.rviz: Fixed Frame is not world")
    check(vm["Views"]["Current"]["Class"] == "rviz_default_plugins/TopDownOrtho", "coverage_swarm.rviz: not top-down")
    shown = {(d["Class"], d["Topic"]["Value"], d["Topic"]["Durability Policy"])
             for d in vm["Displays"] if "Topic" in d}
    want = {("rviz_default_plugins/MarkerArray", "/swarm/markers", "Volatile")}
    want |= {("rviz_default_plugins/Map", f"/region_{j}/density_grid", "Transient Local") for j in range(1, N_REGIONS + 1)}
    check(shown == want, f"coverage_swarm.rviz displays {sorted(shown)}, expected {sorted(want)}")


def check_markers(m: MarkerArray, alloc):
    regions, robots = alloc["region_list"], alloc["robots"]
    by = {}
    for k in m.markers:
        check(k.header.frame_id == "world", f"marker {k.ns}/{k.id} in frame {k.header.frame_id!r}")
        check((k.ns, k.id) not in by, f"marker {k.ns}/{k.id} twice in one array")
        by[(k.ns, k.id)] = k
    count = {ns: sum(1 for (n, _) in by if n == ns) for ns in
             ("grids", "hulls", "centroids", "robots", "sensing", "voronoi", "trajectories")}
    want = {"grids": 1, "hulls": N_REGIONS, "centroids": N_REGIONS, "robots": N_ROBOTS, "sensing": N_ROBOTS,
            "voronoi": N_ROBOTS, "trajectories": N_ROBOTS}
    check(count == want, f"markers per namespace {count}, expected {want}")
    g = by[("grids", 0)]
    check(g.type == Marker.CUBE_LIST and len(g.points) == sum(len(r["cells"]) for r in regions),
          f"grids: {len(g.points)} cubes, expected {sum(len(r['cells']) for r in regions)}")
    pos = {}
    for r in regions:
        j = r["index"] + 1
        h = by[("hulls", j)]
        check(h.type == Marker.LINE_STRIP, f"hull {j} is type {h.type}")
        check(len(h.points) == len(r["hull"]) + 1, f"hull {j}: {len(h.points)} points for {len(r['hull'])} vertices")
        pts = [(p.x, p.y) for p in h.points]
        check(pts[0] == pts[-1], f"hull {j} is not closed")
        check(all(math.dist(a, b) < 1e-9 for a, b in zip(pts, r["hull"])), f"hull {j}: {pts} != {r['hull']}")
        c = by[("centroids", j)]
        check(c.type == Marker.SPHERE and math.dist((c.pose.position.x, c.pose.position.y), r["centroid"]) < 1e-9,
              f"centroid {j} at ({c.pose.position.x}, {c.pose.position.y}), expected {r['centroid']}")
    for rob in robots:
        i, hull = rob["id"] + 1, regions[rob["region"]]["hull"]
        s = by[("robots", i)]
        check(s.type == Marker.SPHERE and s.action == Marker.ADD, f"robot {i}: type {s.type} action {s.action}")
        p = (s.pose.position.x, s.pose.position.y)
        pos[i] = p
        c = by[("sensing", i)]
        check(c.type == Marker.LINE_STRIP and len(c.points) >= 17, f"sensing {i}: {len(c.points)} points")
        check((c.points[0].x, c.points[0].y) == (c.points[-1].x, c.points[-1].y), f"sensing circle {i} not closed")
        radii = [math.dist((q.x, q.y), p) for q in c.points]
        check(all(abs(d - rob["radius_m"]) < 1e-6 for d in radii),
              f"sensing circle {i}: radius {min(radii):.6f}..{max(radii):.6f}, R = {rob['radius_m']}")
        v = by[("voronoi", i)]
        if v.action == Marker.ADD:
            check(len(v.points) >= 4 and (v.points[0].x, v.points[0].y) == (v.points[-1].x, v.points[-1].y),
                  f"voronoi {i}: not a closed polygon ({len(v.points)} points)")
            check(all(inside(hull, q.x, q.y) for q in v.points), f"voronoi cell {i} leaves region {rob['region'] + 1}")
        else:
            check(v.action == Marker.DELETE, f"voronoi {i}: action {v.action}")
        t = by[("trajectories", i)]
        check(t.action in (Marker.ADD, Marker.DELETE), f"trajectory {i}: action {t.action}")
    return pos


def check_grid(j, g: OccupancyGrid, region):
    w, h = g.info.width, g.info.height
    check(g.header.frame_id == "world", f"grid {j}: frame {g.header.frame_id!r}")
    check(w * h == len(g.data), f"grid {j}: {w}×{h} but {len(g.data)} cells")
    check(g.info.resolution == RES, f"grid {j}: resolution {g.info.resolution}")
    check(all(v == -1 or 0 <= v <= 100 for v in g.data), f"grid {j}: values outside {{-1}} ∪ [0, 100]")
    ox, oy = g.info.origin.position.x, g.info.origin.position.y
    check(abs((ox - FIELD_MIN) / RES - round((ox - FIELD_MIN) / RES)) < 1e-9, f"grid {j}: origin x {ox} off the lattice")
    xs, ys = [v[0] for v in region["hull"]], [v[1] for v in region["hull"]]
    check(ox <= min(xs) < ox + RES and ox + w * RES >= max(xs) > ox + (w - 1) * RES, f"grid {j}: x range vs hull {xs}")
    check(oy <= min(ys) < oy + RES and oy + h * RES >= max(ys) > oy + (h - 1) * RES, f"grid {j}: y range vs hull {ys}")
    # Cells whose centre lies in the hull are the known ones: they fill its area up to the boundary cells.
    known = sum(1 for v in g.data if v >= 0)
    area = region["area_m2"]
    perim = sum(math.dist(region["hull"][k], region["hull"][k - 1]) for k in range(len(region["hull"])))
    check(abs(known * RES * RES - area) <= perim * RES, f"grid {j}: {known} known cells for a {area} m² hull")


def decayed_near_robots(g, first, robots, pos):
    """True when the known cells within 0.6 m of this region's robots (positions ≤ 0.3 s from the grid's) are
    below their values in the first grid, ≥ 90 % of them: such a cell is < R of its nearest teammate, so it
    lies in that robot's sensing set S_k and φ decays there."""
    ox, oy, w = g.info.origin.position.x, g.info.origin.position.y, g.info.width
    near = []
    for rob in robots:
        x, y = pos[rob["id"] + 1]
        for iy in range(int((y - 0.6 - oy) / RES), int((y + 0.6 - oy) / RES) + 1):
            for ix in range(int((x - 0.6 - ox) / RES), int((x + 0.6 - ox) / RES) + 1):
                if 0 <= ix < w and 0 <= iy < g.info.height and \
                        math.dist((ox + (ix + 0.5) * RES, oy + (iy + 0.5) * RES), (x, y)) <= 0.6:
                    c = iy * w + ix
                    if g.data[c] >= 0:
                        near.append((g.data[c], first.data[c]))
    return len(near) >= 20 and sum(now < then for now, then in near) >= 0.9 * len(near)


def body(early, procs):
    # RViz started after the nodes, in its own participant (test_early_graph covers participants
    # that exist before the nodes).
    check_rviz_config()
    alloc = allocation()
    regions = alloc["region_list"]
    check(len(regions) == N_REGIONS and len(alloc["robots"]) == N_ROBOTS, "unexpected allocation")
    start_system(procs, sim=False)
    procs.start("swarm_viz", "swarm_viz")
    for j in range(1, N_REGIONS + 1):
        wait_logs(procs, {"swarm_viz": f"region {j}: robots"}, 20)
    ctx = rclpy.Context()
    ctx.init()
    node = rclpy.create_node("interop_rviz_late", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        watch(node, executor, procs, alloc, regions)
    finally:
        executor.shutdown()
        node.destroy_node()
        ctx.try_shutdown()


def watch(node, executor, procs, alloc, regions):
    """Subscribes what RViz would, starts the sim, checks the markers and the grids."""
    arrays, grids = [], {j: [] for j in range(1, N_REGIONS + 1)}
    node.create_subscription(MarkerArray, "/swarm/markers", arrays.append, MARKER_QOS)
    for j in grids:
        node.create_subscription(OccupancyGrid, f"/region_{j}/density_grid", grids[j].append, GRID_QOS)
    topics = ["/swarm/markers"] + [f"/region_{j}/density_grid" for j in grids]
    spin_until(node, lambda: all(node.count_publishers(t) >= 1 for t in topics), 20, procs,
               lambda: f"publishers of {[t for t in topics if node.count_publishers(t) < 1]}", executor)
    procs.start("swarm_sim", "swarm_sim", "--mode", "realtime", "--duration-s", "60")

    # Markers: every array with all regions known is complete and right.
    spin_until(node, lambda: len(arrays) >= 10, 30, procs, lambda: f"10 MarkerArrays (have {len(arrays)})", executor)
    checked = 0
    for m in arrays:
        if sum(1 for k in m.markers if k.ns == "hulls") == N_REGIONS:
            check_markers(m, alloc)
            checked += 1
    check(checked >= 5, f"only {checked} of {len(arrays)} MarkerArrays show every region")

    # Grids: well-formed; then φ decays where the robots are (the robots need a few seconds to arrive).
    done = set()

    def progress():
        for j in grids:
            if j in done or len(grids[j]) < 2:
                continue
            g = grids[j][-1]
            t = stamp_ns(g.header.stamp)
            near = min(arrays, key=lambda m: abs(stamp_ns(m.markers[0].header.stamp) - t))
            if abs(stamp_ns(near.markers[0].header.stamp) - t) > 300_000_000:
                continue
            pos = {k.id: (k.pose.position.x, k.pose.position.y) for k in near.markers if k.ns == "robots"}
            mine = [r for r in alloc["robots"] if r["region"] == j - 1]
            if decayed_near_robots(g, grids[j][0], mine, pos):
                done.add(j)
        return len(done) == N_REGIONS

    spin_until(node, progress, 45, procs, lambda: f"φ to decay near the robots of every region (done: {sorted(done)}, "
                                                  f"grids received {({j: len(v) for j, v in grids.items()})})",
               executor)
    for j, gs in grids.items():
        for g in gs:
            check_grid(j, g, regions[j - 1])
        changed = sum(1 for a, b in zip(gs[0].data, gs[-1].data) if a != b)
        check(changed > 0, f"grid {j}: no cell changed between the first and the last grid")
        print(f"region {j}: {len(gs)} grids {gs[-1].info.width}×{gs[-1].info.height}, "
              f"{sum(1 for v in gs[-1].data if v >= 0)} known cells, {changed} changed")
    print(f"{len(arrays)} MarkerArrays ({checked} checked), {len(arrays[-1].markers)} markers each")


if __name__ == "__main__":
    run_test("rviz_topics", body)
