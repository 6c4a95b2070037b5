"""What recording and ``--live`` (with a viewer connected) cost a ``demo``: wall time and
the session's size.  A benchmark, not a test.

    PYTHONPATH=. .venv/bin/python tools/live_overhead.py [--repeats 3] [--out DIR]

Runs ``remp-robot demo --json`` (planning.workers=1) as: ``--no-record``; recording;
recording with ``--live`` on a free loopback port and a Foxglove WebSocket client
subscribed to every channel (tests/live/client.py).  Prints one JSON object: per variant
the wall times and the demo's CPU time (user + system; steadier than the wall time on a
shared machine), their medians, and the session size; and the overheads against
``--no-record`` in %.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.emulator.support import CLI  # noqa: E402
from tests.live.client import collect, free_port  # noqa: E402

SETTINGS = ["--set", "planning.workers=1"]
ALL_TOPICS = ["/scene", "/tf", "/camera/color", "/camera/depth", "/camera/calibration", "/perception/ortho",
              "/perception/annotations", "/log", "/remp/vacuum", "/remp/step", "/remp/plan", "/robot_description"]


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _demo(extra: list[str], live: bool) -> tuple[float, float, dict, int]:
    port = free_port()
    cmd = CLI + ["demo", "--json", *SETTINGS, *extra] + (["--live", f"127.0.0.1:{port}"] if live else [])
    t0, c0 = time.perf_counter(), _children_cpu_s()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    got = {}
    viewer = None
    if live:
        viewer = threading.Thread(target=lambda: got.update(collect(
            f"ws://127.0.0.1:{port}", ALL_TOPICS, want=10 ** 9, timeout_s=900, alive=lambda: proc.poll() is None)))
        viewer.start()
    out, _ = proc.communicate(timeout=1800)
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - c0  # cpu: the demo's own, as it waited for
    if viewer is not None:
        viewer.join(60)
    received = sum(len(v) for v in got.get("messages", {}).values())
    return wall, cpu, json.loads(out), received


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    out_dir = args.out or Path(tempfile.mkdtemp(prefix="remp-live-bench-"))
    variants = {"no_record": (["--no-record"], False), "record": ([], False), "record_live": ([], True)}
    rows: dict[str, dict] = {k: {"wall_s": [], "cpu_s": [], "session_mb": [], "received": []} for k in variants}
    for r in range(args.repeats):
        for name, (extra, live) in variants.items():  # interleaved: drift in the machine's load hits all alike
            extra = list(extra)
            if name != "no_record":
                extra += ["--set", f"loop.record_dir={out_dir / name / str(r)}"]
            wall, cpu, res, received = _demo(extra, live)
            row = rows[name]
            row["wall_s"].append(round(wall, 2))
            row["cpu_s"].append(round(cpu, 2))
            row["received"].append(received)
            if res.get("session"):
                row["session_mb"].append(round((Path(res["session"]) / "session.mcap").stat().st_size / 1e6, 2))
            row.setdefault("success", []).append(res.get("success"))
    for row in rows.values():
        row["median_wall_s"] = statistics.median(row["wall_s"])
        row["median_cpu_s"] = statistics.median(row["cpu_s"])
    over = {m: {k: round(100 * (v[f"median_{m}"] / rows["no_record"][f"median_{m}"] - 1), 1)
                for k, v in rows.items() if k != "no_record"} for m in ("wall_s", "cpu_s")}
    print(json.dumps({"variants": rows, "overhead_pct": over, "repeats": args.repeats}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
