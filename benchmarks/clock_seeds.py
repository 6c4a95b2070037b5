"""Does a seed give the same plan with and without load?  ``planning.clock`` cpu vs wall.

Runs ``remp-robot bench`` over CASES for each clock, once on the machine as it is and
once with LOAD busy loops (``nice -n 0 python -c 'while 1: pass'``, killed after), and
prints the actions of every (planner, case, seed) side by side, with how many seeds
gave the same plan (the same action sequence: objects, primitives and end poses within
1 mm / 0.01 rad) loaded and unloaded.

    python benchmarks/clock_seeds.py CASES... --out DIR [--planner hbfs --planner pmmr]
        [--trials 5] [--workers 1] [--time-limit 90] [--load 2] [--nice 5] [--taskset 0]
        [--budget S] [--set key=value ...]

Every bench folder is kept (``DIR/<clock>-<idle|loaded>/``); ``DIR/compare.md`` is the
table.  Load averages are recorded before and after each bench.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

BUSY = "while 1: pass"


def _pin(cpus: str | None) -> list[str]:
    return ["taskset", "-c", cpus] if cpus else []


def _start_load(n: int, cpus: str | None) -> list[subprocess.Popen]:
    return [subprocess.Popen(_pin(cpus) + ["nice", "-n", "0", sys.executable, "-c", BUSY], start_new_session=True)
            for _ in range(n)]


def _stop_load(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    for p in procs:
        p.wait(timeout=10)


def _bench(args, clock: str, out: Path) -> None:
    exe = Path(sys.executable).with_name("remp-robot")
    cmd = _pin(args.taskset) + ["nice", "-n", str(args.nice), str(exe), "bench", *args.cases, "--trials", str(args.trials),
           "--seed", str(args.seed), "--workers", str(args.workers), "--time-limit", str(args.time_limit),
           "--set", f"planning.clock={clock}", "--out", str(out)]
    for p in args.planner:
        cmd += ["--planner", p]
    if args.budget is not None:
        cmd += ["--budget", str(args.budget)]
    for kv in args.set or []:
        cmd += ["--set", kv]
    print(" ".join(cmd), flush=True)
    subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL, timeout=args.bench_timeout)


def _rows(folder: Path) -> dict:
    out = {}
    with open(folder / "runs.csv") as f:
        for r in csv.DictReader(f):
            out[(r["planner"], r["case"], int(r["seed"]))] = r
    return out


def _signature(folder: Path, row: dict):
    if not row.get("plan_path"):
        return None
    p = Path(row["plan_path"])
    p = p if p.is_absolute() else folder / p
    if not p.exists():
        return None
    plan = json.loads(p.read_text())
    return [(a["object"], a["primitive"], np.round(np.array(a["path"][-1]) * [1000, 1000, 100]).tolist())
            for a in plan["actions"]]


def _cell(row) -> str:
    if row is None:
        return "–"
    if row["status"] == "solved":
        return row["actions"]
    return f"{row['status'][:5]}({row['actions'] or '-'})"


def compare(root: Path, clocks: list[str]) -> str:
    lines = ["| planner | case | seed | " + " | ".join(f"{c} idle | {c} loaded" for c in clocks) + " |",
             "| --- | --- | --- | " + " | ".join("--- | ---" for _ in clocks) + " |"]
    data = {(c, s): _rows(root / f"{c}-{s}") for c in clocks for s in ("idle", "loaded")
            if (root / f"{c}-{s}" / "runs.csv").exists()}
    keys = sorted({k for d in data.values() for k in d})
    same = {c: [0, 0] for c in clocks}
    for k in keys:
        cells = []
        for c in clocks:
            a, b = data.get((c, "idle"), {}).get(k), data.get((c, "loaded"), {}).get(k)
            cells += [_cell(a), _cell(b)]
            if a is not None and b is not None:
                same[c][1] += 1
                sa, sb = _signature(root / f"{c}-idle", a), _signature(root / f"{c}-loaded", b)
                if sa is not None and sa == sb:
                    same[c][0] += 1
        lines.append(f"| {k[0]} | {k[1]} | {k[2]} | " + " | ".join(cells) + " |")
    lines.append("")
    for c in clocks:
        lines.append(f"- {c} clock: the same plan idle and loaded in {same[c][0]} of {same[c][1]} runs")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--planner", action="append", default=None)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--time-limit", type=float, default=90.0)
    ap.add_argument("--load", type=int, default=2, help="busy loops for the loaded runs")
    ap.add_argument("--nice", type=int, default=5, help="niceness of the benches")
    ap.add_argument("--clock", action="append", default=None)
    ap.add_argument("--budget", type=float, default=None)
    ap.add_argument("--set", action="append", default=None, help="more config overrides (k=v)")
    ap.add_argument("--taskset", default=None, help="CPU list (taskset -c) for the benches and the load")
    ap.add_argument("--only", choices=["idle", "loaded"], default=None)
    ap.add_argument("--bench-timeout", type=float, default=3600.0)
    ap.add_argument("--compare-only", action="store_true")
    args = ap.parse_args()
    args.planner = args.planner or ["hbfs", "pmmr"]
    clocks = args.clock or ["cpu", "wall"]
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.compare_only:
        log = open(args.out / "load.txt", "a")
        for state in ("idle", "loaded"):
            if args.only and state != args.only:
                continue
            procs = _start_load(args.load, args.taskset) if state == "loaded" else []
            try:
                for clock in clocks:
                    log.write(f"{time.strftime('%H:%M:%S')} {clock}-{state} start load {os.getloadavg()}\n")
                    log.flush()
                    _bench(args, clock, args.out / f"{clock}-{state}")
                    log.write(f"{time.strftime('%H:%M:%S')} {clock}-{state} end load {os.getloadavg()}\n")
                    log.flush()
            finally:
                _stop_load(procs)
    table = compare(args.out, clocks)
    (args.out / "compare.md").write_text(table + "\n")
    print(table)


if __name__ == "__main__":
    main()
