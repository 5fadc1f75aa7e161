#!/usr/bin/env python3
"""`swarm_sim --bag DIR` read by tools no one here wrote: a lockstep run's bag opens with PyPI `mcap` +
`mcap-ros2-support` (profile ros2, every message of every channel decoded from its ros2msg schema) and
with `rosbags` (the bag directory, every topic deserialised), and what they decode equals the run's
JSONL record (positions and ζ at every record sample, the final solver counts)."""
# interop-timeout-s: 180
import json
import math
import sys
import tempfile
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import DT_NS, N_REGIONS, N_ROBOTS, check, run_test, start_system  # noqa: E402

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore, get_types_from_msg  # noqa: E402

DURATION_S = 4.0


def body(node, procs):
    tmp = Path(tempfile.mkdtemp(prefix="interop-bag-"))
    bag, record = tmp / "run", tmp / "run.jsonl"
    # The density servers are on wall time here and send φ at grid_rate_hz (2 Hz by default), but
    # the lockstep run takes well under a second: at 50 Hz every run holds grids.
    start_system(procs, sim_args=("--mode", "lockstep", "--duration-s", str(DURATION_S), "--progress", "false",
                                  "--record", str(record), "--bag", str(bag)),
                 density_args=("--grid-rate-hz", "50"))
    sim = procs.procs[-1][1]
    rc = sim.wait(timeout=120)
    check(rc == 0, f"swarm_sim exited {rc}")
    rec = json.loads(record.read_text().splitlines()[0])
    steps = round(DURATION_S * 1e9 / DT_NS)

    # --- mcap + mcap-ros2-support: every message of every channel decoded from its schema.
    mcap_file = bag / "run_0.mcap"
    poses, status, diag = {}, {}, {}
    counts = Counter()
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        check(reader.get_header().profile == "ros2", f"profile {reader.get_header().profile!r}")
        summary = reader.get_summary()
        check(summary is not None and summary.statistics is not None, "a summary with statistics")
        for s in summary.schemas.values():
            check(s.encoding == "ros2msg", f"schema {s.name}: encoding {s.encoding!r}")
        for c in summary.channels.values():
            check(c.message_encoding == "cdr", f"{c.topic}: message encoding {c.message_encoding!r}")
            check(c.metadata.get("topic_type_hash", "").startswith("RIHS01_"), f"{c.topic}: topic_type_hash")
            check("reliability" in c.metadata.get("offered_qos_profiles", ""), f"{c.topic}: offered_qos_profiles")
        check(any(m.name == "rosbag2" and "serialized_metadata" in m.metadata
                  for m in reader.iter_metadata()), "the rosbag2 metadata record")
        for _schema, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            t = channel.topic
            if t == "/swarm/poses":
                k = (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec) // DT_NS
                check(message.log_time == k * DT_NS, f"/swarm/poses of step {k} logged at {message.log_time} ns")
                poses[k] = [(p.position.x, p.position.y) for p in msg.poses]
            elif t.endswith("/status") and t.startswith("/region_"):
                status[(msg.step, msg.region_index)] = (msg.density_integral, msg.model_integral)
            elif t == "/diagnostics":
                diag[message.log_time // DT_NS] = msg
    check(sum(counts.values()) == summary.statistics.message_count,
          f"{sum(counts.values())} decoded, statistics say {summary.statistics.message_count}")
    check(set(counts) == {c.topic for c in summary.channels.values()}, "every channel has messages")
    check(sorted(poses) == list(range(steps + 1)), f"/swarm/poses of steps {min(poses)}..{max(poses)}")

    # --- The JSONL record: positions and ζ at every record sample.
    samples = rec["samples"]
    for s, t in enumerate(samples["t_s"]):
        k = round(t * 1e9 / DT_NS)
        for i in range(N_ROBOTS):
            x, y = poses[k][i]
            check(abs(x - samples["x"][i][s]) <= 1e-6 and abs(y - samples["y"][i][s]) <= 1e-6,
                  f"robot {i + 1} at t = {t}: bag ({x}, {y}) vs record ({samples['x'][i][s]}, {samples['y'][i][s]})")
        parts = [status[(k, j)] for j in range(1, N_REGIONS + 1)]
        zeta = sum(a for a, _ in parts) / sum(b for _, b in parts)
        check(math.isclose(zeta, samples["zeta"][s], rel_tol=0, abs_tol=1e-9),
              f"ζ at t = {t}: bag {zeta} vs record {samples['zeta'][s]}")
    final = diag[steps]
    for i, q in enumerate(rec["qp"]):
        st = next(s for s in final.status if s.name == f"coverage_swarm: robot_{i + 1}")
        kv = {v.key: v.value for v in st.values}
        check(int(kv["qp_solves"]) == q["solves"] and int(kv["qp_fallbacks"]) == q["fallbacks"],
              f"robot {i + 1}: final diagnostics' solver counts {kv} vs record {q}")

    # --- rosbags: the bag directory; every topic deserialised with types from the bag's own schemas.
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as r:
        check(r.message_count == summary.statistics.message_count, f"rosbags counts {r.message_count}")
        types = {}
        for c in r.connections:
            types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
        store.register(types)
        seen = Counter()
        for c, _t, raw in r.messages():
            m = store.deserialize_cdr(raw, c.msgtype)
            seen[c.topic] += 1
            if c.topic == "/swarm/poses":
                k = (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) // DT_NS
                check([(p.position.x, p.position.y) for p in m.poses] == poses[k], f"rosbags: poses of step {k}")
    check(seen == counts, f"rosbags read {sum(seen.values())} messages, mcap {sum(counts.values())}")
    print(f"bag: {sum(counts.values())} messages on {len(counts)} topics, {mcap_file.stat().st_size} B")


if __name__ == "__main__":
    run_test("bag", body)
