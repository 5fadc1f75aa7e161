#!/usr/bin/env python3
"""Start-up soak: starts the demo (launch_specs/demo.yaml, every node a process) over and over and
counts the starts in which every robot answered step 0 within swarm_sim's start-up timeout.

    python3 scripts/startup-soak.py [--plain N] [--secured M] [--bin-dir DIR] [--startup-timeout-s S]
                                    [--duration-s S] [--domains LIST] [--logs DIR] [--keep-logs]

--plain N (default 200) plain starts and --secured M (default 100) secured ones (every node with its
enclave of a keystore made for the run by swarm_keystore), interleaved in proportion. The binaries
are those in --bin-dir (default target/release): build them first, with `--features
coverage-nodes/security` when M > 0 (`cargo build --release --workspace --bins --features
coverage-nodes/security`; such binaries run the plain starts plain). A start joined when swarm_sim
logged "every robot answered step 0" within --startup-timeout-s (default 60, swarm_sim's
default); it then runs --duration-s (default 1) of real time and the launch ends. Starts rotate over
the ROS domains of --domains (default 140-149,180-189), so a domain is reused only after its
previous run's endpoints have gone. Each start's output goes to --logs (default out/startup-soak/);
the logs of starts that joined and ended well are removed unless --keep-logs. Prints one line per
start and a summary per kind (joined / starts, time from the launch to the join: p50, p90, max);
exits 1 if a start did not join, 2 on bad arguments. Run it inside a network namespace of its own
when other DDS programs share the machine (`ip netns exec NS python3 scripts/startup-soak.py`).
"""
import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JOINED = "every robot answered step 0"
# The demo's default layout (clustered-heterogeneous, the config's ℓ): what the keystore must cover.
DEMO_ROBOTS, DEMO_REGIONS = 6, 3


def domains_arg(text):
    """'140-149,180-189' → [140, ..., 149, 180, ..., 189]."""
    out = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
            else:
                a = b = int(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--domains: '{part}' is not a domain id or a range A-B")
        if not (0 <= a <= b <= 232):
            raise argparse.ArgumentTypeError(f"--domains: '{part}' is outside 0..232 or not ascending")
        out.extend(range(a, b + 1))
    if not out:
        raise argparse.ArgumentTypeError("--domains: no domain given")
    return out


def positive(kind):
    def parse(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a number")
        if v < 0 or (kind is float and not v > 0):
            raise argparse.ArgumentTypeError(f"'{text}' must be {'positive' if kind is float else 'at least 0'}")
        return v

    return parse


def order(plain, secured):
    """The kinds of the starts, interleaved in proportion (Bresenham)."""
    total = plain + secured
    kinds, s_done = [], 0
    for i in range(total):
        # Secured starts due after i + 1 starts: round((i + 1) * secured / total).
        due = ((i + 1) * secured * 2 + total) // (2 * total)
        if due > s_done:
            kinds.append("secured")
            s_done += 1
        else:
            kinds.append("plain")
    return kinds


def pct(values, p):
    v = sorted(values)
    return v[min(len(v) - 1, int(p * len(v)))] if v else float("nan")


def one_start(args, kind, domain, keystore, log_path):
    """Runs one launch; returns (joined_after_s or None, exit code, why)."""
    cmd = [
        str(args.bin_dir / "swarm"), "launch", str(ROOT / "launch_specs/demo.yaml"),
        f"duration:={args.duration_s}", f"startup_timeout_s:={args.startup_timeout_s}",
    ]
    if kind == "secured":
        cmd += ["security:=true", f"keystore:={keystore}"]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    for k in ("ROS_SECURITY_ENABLE", "ROS_SECURITY_KEYSTORE", "ROS_SECURITY_STRATEGY"):
        env.pop(k, None)
    joined = [None]
    t0 = time.monotonic()
    with open(log_path, "w") as log:
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, cwd=ROOT,
                             text=True, errors="replace", start_new_session=True)

        def pump():
            for line in p.stdout:
                if joined[0] is None and JOINED in line:
                    joined[0] = time.monotonic() - t0
                log.write(line)

        reader = threading.Thread(target=pump, daemon=True)
        reader.start()
        # The launch ends by itself: the join (or swarm_sim's start-up timeout), the run, the shutdown.
        limit = args.startup_timeout_s + args.duration_s + 30.0
        try:
            rc = p.wait(timeout=limit)
            why = "" if rc == 0 else f"launch exit code {rc}"
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            rc = p.wait()
            why = f"launch still running after {limit:.0f} s: killed"
        reader.join(timeout=10)
    if joined[0] is not None and joined[0] > args.startup_timeout_s:
        why = why or "joined after the start-up timeout"
        return None, rc, why
    return joined[0], rc, why


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plain", type=positive(int), default=200, metavar="N")
    ap.add_argument("--secured", type=positive(int), default=100, metavar="M")
    ap.add_argument("--bin-dir", type=Path, default=ROOT / "target/release", metavar="DIR")
    ap.add_argument("--startup-timeout-s", type=positive(float), default=60.0, metavar="S")
    ap.add_argument("--duration-s", type=positive(float), default=1.0, metavar="S")
    ap.add_argument("--domains", type=domains_arg, default=domains_arg("140-149,180-189"), metavar="LIST")
    ap.add_argument("--logs", type=Path, default=ROOT / "out/startup-soak", metavar="DIR")
    ap.add_argument("--keep-logs", action="store_true")
    args = ap.parse_args()
    if args.plain + args.secured == 0:
        ap.error("--plain and --secured are both 0: nothing to start")
    need = ["swarm", "swarm_sim", "task_allocator", "density_server", "coverage_controller", "swarm_viz"]
    if args.secured:
        need.append("swarm_keystore")
    missing = [b for b in need if not (args.bin_dir / b).is_file()]
    if missing:
        ap.error(f"--bin-dir {args.bin_dir}: no {', '.join(missing)} (build the workspace's binaries first)")
    args.logs.mkdir(parents=True, exist_ok=True)

    tmp = tempfile.mkdtemp(prefix="startup-soak.")
    keystore = Path(tmp) / "keystore"
    try:
        if args.secured:
            r = subprocess.run([str(args.bin_dir / "swarm_keystore"), "create-swarm", str(keystore),
                                "--robots", str(DEMO_ROBOTS), "--regions", str(DEMO_REGIONS)],
                               capture_output=True, text=True)
            if r.returncode != 0:
                print(f"startup-soak: swarm_keystore create-swarm failed:\n{r.stdout}{r.stderr}", file=sys.stderr)
                return 1
        kinds = order(args.plain, args.secured)
        results = {"plain": [], "secured": []}
        for i, kind in enumerate(kinds):
            domain = args.domains[i % len(args.domains)]
            log_path = args.logs / f"start-{i + 1:04d}-{kind}.log"
            after, rc, why = one_start(args, kind, domain, keystore, log_path)
            ok = after is not None
            results[kind].append((after, why))
            if ok and not why and not args.keep_logs:
                log_path.unlink()
            state = f"joined after {after:.2f} s" if ok else "did NOT join"
            extra = f" ({why}; log: {log_path})" if why else ""
            print(f"start {i + 1:4d}/{len(kinds)} {kind:7s} domain {domain:3d}: {state}{extra}", flush=True)
    except KeyboardInterrupt:
        print("startup-soak: interrupted", file=sys.stderr)
        return 130
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    failed = False
    for kind, rs in results.items():
        if not rs:
            continue
        times = [a for a, _ in rs if a is not None]
        bad_exits = sum(1 for a, why in rs if a is not None and why)
        failed |= len(times) < len(rs)
        line = (f"{kind}: {len(times)}/{len(rs)} starts had every robot answer step 0 within "
                f"{args.startup_timeout_s:g} s")
        if times:
            line += f"; launch → join p50 {pct(times, 0.5):.2f} s, p90 {pct(times, 0.9):.2f} s, max {max(times):.2f} s"
        if bad_exits:
            line += f"; {bad_exits} joined but the launch then failed (logs in {args.logs})"
        print(line)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
