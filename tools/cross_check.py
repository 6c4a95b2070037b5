"""Cross-check the project's ``remp-robot check`` against an outside plan checker.

Usage:
    python tools/cross_check.py --checker shared/tools/check_plan.py SCENE_DIR PLAN_DIR
    python tools/cross_check.py --checker CHECKER --scene SCENE.json PLAN_DIR_OR_FILE...

Every ``remp-plan/1``-looking JSON file under PLAN_DIR (recursively; any JSON file that is
not a ``remp-scene/1`` case, so that broken plans are checked too) is paired with a case:
by the plan's ``"scene"`` name, else by the longest case name or file stem found in the
plan's file name, or with ``--scene`` for all.  Both checkers run in subprocesses (the
outside one as ``python CHECKER SCENE PLAN``, the project's as ``python -m
remp_robot.cli.main check SCENE PLAN --json``) and their ``valid`` / ``reached_goal``
verdicts are compared.  A checker that exits 2 (cannot read the input) gives no verdict.

Exit 0 when every pair agrees, 1 when any disagrees, 2 on bad usage.
This script is not a test and is never imported by the project: the outside checker is
an independent judge, only ever run as a separate process.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

PROJECT_CHECK = [sys.executable, "-m", "remp_robot.cli.main", "check"]


@dataclass
class Verdict:
    code: int
    valid: bool | None = None
    reached_goal: bool | None = None
    errors: list = field(default_factory=list)
    note: str = ""

    @property
    def has_verdict(self) -> bool:
        return self.valid is not None


@dataclass
class Row:
    scene: str
    plan: str
    outside: Verdict
    project: Verdict
    status: str


def _load(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None


def _run(cmd: list[str], timeout: float) -> Verdict:
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return Verdict(-1, note=f"timed out after {timeout:g} s")
    note = r.stderr.strip().splitlines()[-1][:200] if r.stderr.strip() else ""
    if "Traceback" in r.stderr:
        note = "TRACEBACK: " + note
    try:
        out = json.loads(r.stdout)
    except ValueError:
        return Verdict(r.returncode, note=note or f"no JSON on stdout (exit {r.returncode})")
    if not isinstance(out, dict) or "valid" not in out:
        return Verdict(r.returncode, note="stdout JSON has no 'valid'")
    reached = out.get("reached_goal")
    return Verdict(r.returncode, bool(out["valid"]), None if reached is None else bool(reached),
                   list(out.get("errors") or []), note)


def compare(outside: Verdict, project: Verdict) -> str:
    if not outside.has_verdict and not project.has_verdict:
        return "agree (both reject the input)"
    if outside.has_verdict != project.has_verdict:
        who = "outside" if not outside.has_verdict else "project"
        return f"DISAGREE: no verdict from {who}"
    diffs = [k for k in ("valid", "reached_goal") if getattr(outside, k) != getattr(project, k)]
    if diffs:
        return "DISAGREE: " + ", ".join(
            f"{k} outside={getattr(outside, k)} project={getattr(project, k)}" for k in diffs)
    return "agree"


def find_cases(scene_dir: Path) -> dict[str, Path]:
    """Case name (and file stem) -> path, for every remp-scene/1 file under ``scene_dir``."""
    cases: dict[str, Path] = {}
    for p in sorted(scene_dir.rglob("*.json")):
        d = _load(p)
        if isinstance(d, dict) and d.get("format") == "remp-scene/1":
            cases.setdefault(str(d.get("name", p.stem)), p)
            cases.setdefault(p.stem, p)
    return cases


def find_plans(plan_args: list[Path]) -> list[Path]:
    plans = []
    for a in plan_args:
        files = sorted(a.rglob("*.json")) if a.is_dir() else [a]
        for p in files:
            d = _load(p)
            if isinstance(d, dict) and d.get("format") == "remp-scene/1":
                continue  # a case, not a plan
            plans.append(p)
    return plans


def pair(plan: Path, cases: dict[str, Path]) -> Path | None:
    d = _load(plan)
    if isinstance(d, dict) and isinstance(d.get("scene"), str) and d["scene"] in cases:
        return cases[d["scene"]]
    stem = plan.stem
    hits = [name for name in cases if name and name in stem]
    return cases[max(hits, key=len)] if hits else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--checker", required=True, type=Path, help="the outside checker (check_plan.py)")
    ap.add_argument("--scene", type=Path, help="pair every plan with this case instead of searching SCENE_DIR")
    ap.add_argument("--jobs", type=int, default=2, help="pairs checked in parallel (default 2)")
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per checker run (default 120)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    ap.add_argument("-v", "--verbose", action="store_true", help="print the errors of each side")
    ap.add_argument("paths", nargs="+", type=Path, metavar="SCENE_DIR PLAN_DIR",
                    help="without --scene: SCENE_DIR then PLAN_DIR(s) or plan files; with --scene: plans")
    args = ap.parse_args(argv)
    if not args.checker.is_file():
        ap.error(f"no such checker: {args.checker}")
    if args.scene is not None:
        if not args.scene.is_file():
            ap.error(f"no such case: {args.scene}")
        cases, plan_args = {}, args.paths
    else:
        if len(args.paths) < 2 or not args.paths[0].is_dir():
            ap.error("give SCENE_DIR and PLAN_DIR (or --scene SCENE.json and plans)")
        cases, plan_args = find_cases(args.paths[0]), args.paths[1:]
    for p in plan_args:
        if not p.exists():
            ap.error(f"no such plan file or folder: {p}")
    plans = find_plans(plan_args)
    jobs, unpaired = [], []
    for p in plans:
        s = args.scene if args.scene is not None else pair(p, cases)
        (jobs.append((s, p)) if s is not None else unpaired.append(p))

    def one(job) -> Row:
        scene, plan = job
        outside = _run([sys.executable, str(args.checker), str(scene), str(plan)], args.timeout)
        project = _run([*PROJECT_CHECK, str(scene), str(plan), "--json"], args.timeout)
        return Row(str(scene), str(plan), outside, project, compare(outside, project))

    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        rows = list(pool.map(one, jobs))
    bad = [r for r in rows if r.status.startswith("DISAGREE")]
    tracebacks = [r for r in rows if "TRACEBACK" in r.project.note]
    if args.json:
        print(json.dumps({"pairs": len(rows), "agree": len(rows) - len(bad), "disagree": len(bad),
                          "unpaired": [str(p) for p in unpaired],
                          "project_tracebacks": [r.plan for r in tracebacks],
                          "rows": [asdict(r) for r in rows]}, indent=1))
    else:
        def fmt(v: Verdict) -> str:
            if not v.has_verdict:
                return f"exit {v.code} (no verdict)"
            return f"valid={str(v.valid):5} reached={str(v.reached_goal):5} exit {v.code}"

        width = max([len(Path(r.plan).name) for r in rows] + [4])
        print(f"{'plan':{width}}  {'case':14}  {'outside':34}  {'project':34}  result")
        for r in rows:
            print(f"{Path(r.plan).name:{width}}  {Path(r.scene).stem:14}  {fmt(r.outside):34}  "
                  f"{fmt(r.project):34}  {r.status}")
            if args.verbose or r.status.startswith("DISAGREE"):
                for side, v in (("outside", r.outside), ("project", r.project)):
                    for e in v.errors[:4]:
                        print(f"{'':{width}}    {side}: {e}")
                    if v.note and not v.has_verdict:
                        print(f"{'':{width}}    {side}: {v.note}")
        for p in unpaired:
            print(f"{p.name}: no case found for this plan (use --scene)", file=sys.stderr)
        print(f"\n{len(rows)} pairs: {len(rows) - len(bad)} agree, {len(bad)} disagree"
              + (f", {len(unpaired)} unpaired" if unpaired else "")
              + (f"; project tracebacks: {len(tracebacks)}" if tracebacks else ""))
    return 1 if bad or tracebacks else 0


if __name__ == "__main__":
    sys.exit(main())
