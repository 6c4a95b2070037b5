"""What recording and ``--live`` (with a viewer connected) cost a ``demo``: wall time and
the session's size.  A benchmark, not a test.

    PYTHONPATH=. .venv/bin/python tools/live_overhead.py --repeats 5 --out docs/results/live-overhead

The same demo's wall time drifts from run to run by more than recording costs (its CPU
work is the same, the shared machine's speed is not), so each recorded run also gives
recording's own time measured inside it (``writer_s``: the recorder on the run's threads;
``arm_frames_s``: the arm sampler's thread; from the session's ``session.json``), a share
of that run's wall time in which the drift cancels; with ``--live``, ``server_s``: the CPU
time of the SDK's server threads (``tokio-rt-worker``, read from ``/proc`` while it runs),
which send to the viewer beside the loop.

Runs ``remp-robot demo --json`` (planning.workers=1) as: ``--no-record``; recording;
recording with ``--live`` on a free loopback port and a Foxglove WebSocket client
subscribed to every channel (tests/live/client.py) that receives every message
(``record_live``), and one that also decodes each with its schema in Python
(``record_live_decoding``: the viewer's own work, on the same two cores), the four in
turn, ``--repeats`` times, each repeat starting one variant later (a machine that slows
as it stays busy would otherwise always hit the later variants).  Each run is a ``live``
row (``remp-bench-row/1``) in ``DIR/rows.jsonl``: the demo's wall time and its CPU time
(user + system, its children's too), the session's size, the messages the viewer got.
``--paired`` runs ``record`` and ``record_live`` each at the same time as a ``no_record``
demo, each demo (and its viewer) pinned to a core of its own, swapped every other repeat;
with ``--unpinned`` neither demo is pinned and the viewer runs in a process of its own
(as Foxglove would), so the scheduler places the three.
Prints the table ``bench summary`` makes of them (medians, and what each variant adds to
``no_record``).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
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
from remp_robot.bench.rows import RowContext, RowSink, Status  # noqa: E402
from remp_robot.bench.summary import live_tables  # noqa: E402
from remp_robot.bench.table import markdown_table  # noqa: E402

SETTINGS = ["--set", "planning.workers=1"]
DEMO_BOUND_S = 1800.0  # one demo at most (about 30 s here)
ALL_TOPICS = ["/scene", "/tf", "/camera/color", "/camera/depth", "/camera/calibration", "/perception/ortho",
              "/perception/annotations", "/log", "/remp/vacuum", "/remp/step", "/remp/plan", "/robot_description"]


def _threads_cpu_s(pid: int) -> dict[int, tuple[str, float]]:
    """Each thread of ``pid``: its name and its CPU time (user + system) so far (Linux)."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            out[int(task.name)] = (name, (int(fields[11]) + int(fields[12])) / tick)
        except (OSError, ValueError, IndexError):
            continue  # ended between the listing and the read
    return out


def _server_cpu_s(pid: int, done: threading.Event, every_s: float = 0.25) -> dict:
    """The CPU time of the SDK's server threads (``tokio-rt-worker``: the WebSocket sends)
    of ``pid`` until ``done``, by reading its threads every ``every_s`` (the last reading
    is at most that old when it ends)."""
    seen: dict[int, tuple[str, float]] = {}
    while not done.wait(every_s):
        with contextlib.suppress(OSError):
            seen.update(_threads_cpu_s(pid))
    return {"server_s": round(sum(c for n, c in seen.values() if n.startswith("tokio")), 2)}


def _viewer_process(port: int, demo_pid: int, decode: bool) -> dict:
    """A viewer in a process of its own, subscribed to every channel until the demo ends:
    ``{"messages": {topic: [None] * count}}`` (the counts, as :func:`collect` gives them)."""
    code = ("import json, os, sys; from tests.live.client import collect\n"
            "def alive():\n    try:\n        os.kill(int(sys.argv[2]), 0)\n        return True\n"
            "    except OSError:\n        return False\n"
            "got = collect(sys.argv[1], json.loads(sys.argv[3]), want=10 ** 9, timeout_s=900, alive=alive, "
            "decode=sys.argv[4] == '1')\n"
            "print(json.dumps({t: len(v) for t, v in got.get('messages', {}).items()}))")
    r = subprocess.run([sys.executable, "-c", code, f"ws://127.0.0.1:{port}", str(demo_pid), json.dumps(ALL_TOPICS),
                        "1" if decode else "0"], capture_output=True, text=True, cwd=ROOT, timeout=DEMO_BOUND_S + 60)
    counts = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 and r.stdout.strip() else {}
    return {"messages": {t: [None] * n for t, n in counts.items()}}


def _demo(extra: list[str], live: str, core: int | None = None,
          own_viewer: bool = False) -> tuple[float, float, dict, int, float | None]:
    """One demo: its wall time, its CPU time (its own and its children's, from ``wait4``),
    its JSON, the messages its viewer got and its server threads' CPU.  ``core``: the demo,
    its children and its viewer thread on that CPU only.  ``own_viewer``: the viewer in a
    process of its own (:func:`_viewer_process`), unpinned."""
    port = free_port()
    cmd = CLI + ["demo", "--json", *SETTINGS, *extra] + (["--live", f"127.0.0.1:{port}"] if live else [])
    pin = (lambda: os.sched_setaffinity(0, {core})) if core is not None else None
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, preexec_fn=pin)
    done = threading.Event()
    got: dict = {}
    server: dict = {}

    def view() -> None:
        if pin is not None:
            pin()  # this thread only (Linux: a thread's own affinity)
        got.update(collect(f"ws://127.0.0.1:{port}", ALL_TOPICS, want=10 ** 9, timeout_s=900,
                           alive=lambda: not done.is_set(), decode=live == "decoding"))

    def view_process() -> None:
        got.update(_viewer_process(port, proc.pid, live == "decoding"))

    threads = [threading.Thread(target=lambda: server.update(_server_cpu_s(proc.pid, done)), daemon=True)]
    if live:
        threads.append(threading.Thread(target=view_process if own_viewer else view, daemon=True))
    for t in threads:
        t.start()
    bound = threading.Timer(DEMO_BOUND_S, proc.kill)  # a demo that hangs ends as a crashed row
    bound.start()
    try:
        out = proc.stdout.read()
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    finally:
        bound.cancel()
        done.set()
        if proc.returncode is None:
            proc.kill()
            proc.wait(30)
    wall, cpu = time.perf_counter() - t0, usage.ru_utime + usage.ru_stime
    for t in threads:
        t.join(60)
    if proc.returncode < 0:
        raise RuntimeError(f"the demo ended by signal {-proc.returncode} (its bound: {DEMO_BOUND_S:.0f} s)")
    received = sum(len(v) for v in got.get("messages", {}).values())
    return wall, cpu, json.loads(out), received, server.get("server_s")


VARIANTS = {"no_record": (["--no-record"], ""), "record": ([], ""), "record_live": ([], "receiving"),
            "record_live_decoding": ([], "decoding")}


def _run(name: str, r: int, sessions: Path, core: int | None = None, own_viewer: bool = False) -> dict:
    """One variant's demo as a row's fields (a failed run too)."""
    extra, live = VARIANTS[name]
    extra = list(extra) + ([] if name == "no_record" else ["--set", f"loop.record_dir={sessions / name / str(r)}"])
    try:
        wall, cpu, res, received, server_s = _demo(extra, live, core, own_viewer)
    except Exception as e:  # noqa: BLE001 - a failed run is a row too
        return dict(outcome=Status.CRASHED, error=str(e).splitlines()[0] if str(e) else type(e).__name__,
                    figures={"wall_s": 0.0, "cpu_s": 0.0})
    folder = Path(res["session"]) if res.get("session") else None
    mb = round((folder / "session.mcap").stat().st_size / 1e6, 2) if folder else None
    cost = json.loads((folder / "session.json").read_text()).get("recording_s") or {} if folder else {}
    return dict(outcome=Status.SOLVED if res.get("success") else Status.UNSOLVED,
                figures={"wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "session_mb": mb, "received": received,
                         "writer_s": cost.get("writer"), "arm_frames_s": cost.get("arm_frames"),
                         "server_s": server_s if live else None})


def _side_by_side(name: str, r: int, sessions: Path, pinned: bool = True) -> tuple[dict, dict]:
    """``no_record`` and ``name`` at the same time, each on a core of its own (swapped every
    other repeat) or, not ``pinned``, where the scheduler puts them with the viewer in a
    process of its own: the machine's drift hits both at once."""
    cores = ((0, 1) if r % 2 == 0 else (1, 0)) if pinned else (None, None)
    out: dict[str, dict] = {}
    pair = [threading.Thread(target=lambda n=n, c=c: out.update({n: _run(n, r, sessions / "paired", c,
                                                                          own_viewer=not pinned)}))
            for n, c in zip(("no_record", name), cores)]
    for t in pair:
        t.start()
    for t in pair:
        t.join()
    base, other = out["no_record"], out[name]
    base["figures"].update(beside=name, beside_wall_s=other["figures"]["wall_s"] or None)
    other["figures"].update(beside="no_record", beside_wall_s=base["figures"]["wall_s"] or None)
    return base, other


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--paired", action="store_true",
                    help="run each recorded variant at the same time as a no_record demo, on the other core")
    ap.add_argument("--unpinned", action="store_true",
                    help="with --paired: no demo pinned, the viewer in a process of its own")
    ap.add_argument("--out", type=Path, required=True, help="the rows' folder (rows.jsonl, command.txt)")
    args = ap.parse_args()
    if args.unpinned and not args.paired:
        ap.error("--unpinned goes with --paired")
    if args.paired and len(os.sched_getaffinity(0)) < 2:
        ap.error("--paired needs two CPUs")
    sessions = Path(tempfile.mkdtemp(prefix="remp-live-bench-"))
    ctx = RowContext.here("live", {"bench": "live", "settings": " ".join(SETTINGS),
                                   **({"paired": "side by side" + (", unpinned, viewer process" if args.unpinned
                                                                   else "")} if args.paired else {})},
                          command=shlex.join(["tools/live_overhead.py", *sys.argv[1:]]))
    with RowSink(args.out, context=ctx) as sink:
        for r in range(args.repeats):
            if args.paired:
                for name in ("record", "record_live"):
                    for got in zip(("no_record", name), _side_by_side(name, r, sessions, not args.unpinned)):
                        sink.write(ctx.row(case="demo", planner=got[0], trial=r, seed=r, **got[1]))
                continue
            names = list(VARIANTS)
            # each repeat in another order: a drift with time hits every variant alike
            names = names[r % len(names):] + names[:r % len(names)]
            for name in names:
                sink.write(ctx.row(case="demo", planner=name, trial=r, seed=r, **_run(name, r, sessions)))
        rows = sink.rows
    for t in live_tables(args.out.name, rows):
        print(markdown_table(t.header, t.rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
