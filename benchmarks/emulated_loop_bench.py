"""The closed loop on the emulated lab cell, case by case, scored by the emulator's truth.

For each case: ``remp-robot emulate serve`` (its own process, own loopback address), the
goal photo from the sim (``capture --backend sim --state goal``), ``run --backend ur
--config <config-out> --yes``, then ``emulate state --json``.  One CSV row per case,
failed and timed-out runs included.  Also the emulator's CPU use over the run
(``/proc/<pid>/stat``, user+system over wall time).

The emulator and the run each get a session of their own (``start_new_session``): they
stand for two machines, and where the kernel shares the CPU by session
(``CONFIG_SCHED_AUTOGROUP``) one session would make the controller, the driver, its
ur-rtde processes and the planner compete for one share (and ``nice`` does not act
across sessions there).  Every child (the emulator, the capture, the run) gets SIGTERM when
this process dies, however it ends (``PR_SET_PDEATHSIG``): a run stops its arm and closes
its session on SIGTERM.

    nice -n 10 python benchmarks/emulated_loop_bench.py --cases benchmarks/inputs/emulated/*.json \\
        --out docs/bench/emulated --timeout 900
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from remp_robot.procs import die_with_parent
from remp_robot.emulator.cell import ask

CLI = [sys.executable, "-m", "remp_robot"]


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_case(case: Path, out: Path, host: str, args: argparse.Namespace) -> dict:
    d = out / case.stem
    d.mkdir(parents=True, exist_ok=True)
    cfg = d / "emu.yaml"
    cfg.unlink(missing_ok=True)
    log = open(d / "emulator.log", "wb")
    emu = subprocess.Popen(CLI + ["emulate", "serve", "--host", host, "--scene", str(case), "--config-out", str(cfg),
                                  "--rate", str(args.rate)], stdout=log, stderr=subprocess.STDOUT,
                           start_new_session=True, preexec_fn=die_with_parent)
    row = {"case": case.stem, "rate_hz": args.rate}
    try:
        t_wait = time.monotonic() + 180
        while not cfg.exists() and time.monotonic() < t_wait and emu.poll() is None:
            time.sleep(0.1)
        if not cfg.exists():
            raise RuntimeError(f"the emulator did not start: {(d / 'emulator.log').read_text()[-500:]}")
        subprocess.run(CLI + ["capture", "--backend", "sim", "--scene", str(case), "--state", "goal",
                              "--out", str(d / "goal.png")], check=True, capture_output=True, timeout=300,
                       preexec_fn=die_with_parent)
        c0, t0 = cpu_s(emu.pid), time.monotonic()
        cmd = CLI + ["run", "--backend", "ur", "--config", str(cfg), "--goal", str(d / "goal.png"), "--yes",
                     "--scene", str(case), "--record", str(d / "session"), "--json", "--seed", str(args.seed),
                     "--set", f"ur.watchdog_hz={args.watchdog_hz}", *args.run_args]
        try:
            r = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout, start_new_session=True,
                               preexec_fn=die_with_parent)
            row["exit"] = r.returncode
            res = json.loads(r.stdout) if r.stdout.strip().startswith("{") else {}
            (d / "run.stderr").write_text(r.stderr)
            row.update(actions=res.get("actions"), stopped=(res.get("stopped") or "")[:120])
        except subprocess.TimeoutExpired:
            row.update(exit="timeout", actions=None, stopped=f"timed out after {args.timeout} s")
        wall = time.monotonic() - t0
        row.update(wall_s=round(wall, 1), emulator_cpu_pct=round(100 * (cpu_s(emu.pid) - c0) / wall, 1))
        st = ask(host, {"op": "state"}, timeout_s=60)["state"]
        (d / "emulator_state.json").write_text(json.dumps(st, indent=1))   # its events say why a program stopped
        errs = st["objects"].values()
        row.update(success=st["success"], worst_mm=round(1e3 * max(e["position_error_m"] for e in errs), 2),
                   worst_deg=round(max(e["angle_error_rad"] for e in errs) * 57.2958, 2),
                   safety=st["safety_mode"])
    finally:
        emu.terminate()
        try:
            emu.wait(10)
        except subprocess.TimeoutExpired:
            emu.kill()
        log.close()
    return row


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--rate", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=900)
    ap.add_argument("--watchdog-hz", type=float, default=5.0)
    ap.add_argument("--run-args", nargs=argparse.REMAINDER, default=[])
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "runs.csv"
    fields = ["case", "rate_hz", "exit", "success", "actions", "worst_mm", "worst_deg", "wall_s",
              "emulator_cpu_pct", "safety", "stopped"]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        for i, case in enumerate(args.cases):
            row = run_case(case, args.out, f"127.0.{100 + i % 100}.{5 + i // 100}", args)
            w.writerow({k: row.get(k) for k in fields})
            f.flush()
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
