"""Benchmark runs: every (case, planner, trial) planned in its own process, hard-bounded.

Each run forks a child that calls :func:`remp_robot.planning.api.plan_scene` and sends
the plan back through a pipe.  The child starts its own process group, so that when
it overruns its wall-clock bound the whole group (the planner's worker processes
included) is killed.  A run always yields a :class:`RunRow`, whatever happened:

* ``solved``: the plan is valid and reaches the goal (per the project's checker);
* ``unsolved``: the plan is valid but does not reach the goal;
* ``invalid``: the plan breaks a rule of ``remp-plan/1``, or claims to be solved but
  does not reach the goal; it counts as failed and is logged as an error;
* ``timeout``: the child was killed at the hard bound;
* ``crashed``: the planner raised, or the child died without answering.

The child is *forked* (not spawned) so that planners registered at run time (tests,
plug-ins) exist in it, and no scene or config has to be pickled.  Plans are checked in
the parent with :func:`remp_robot.geometry.plan_check.check_plan` on the plan as it is
written to disk (after rounding).
"""
from __future__ import annotations

import csv
import enum
import logging
import math
import multiprocessing as mp
import os
import re
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from remp_robot.config import Config
from remp_robot.errors import InputError, PlanFormatError, SceneFormatError
from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.scene_rules import validated
from remp_robot.model.io import SCENE_FORMAT, plan_from_dict, plan_to_dict, read_json, scene_from_dict, write_json
from remp_robot.model.scene import Scene
from remp_robot.planning.api import PlanOptions, plan_scene
from remp_robot.planning.costs import RobotTimeModel
from remp_robot.planning.lower_bound import action_lower_bound

log = logging.getLogger(__name__)


class Status(str, enum.Enum):
    SOLVED = "solved"
    UNSOLVED = "unsolved"
    INVALID = "invalid"
    TIMEOUT = "timeout"
    CRASHED = "crashed"


@dataclass(frozen=True)
class BenchCase:
    """One case of a benchmark: its name (the file stem), scene and action lower bound."""

    name: str
    path: Path
    scene: Scene
    lower_bound: int


@dataclass(frozen=True)
class BenchOptions:
    planners: tuple[str, ...]
    trials: int = 1
    seed: int = 0  # trial t runs with seed + t, for every planner and case
    workers: int = 0
    budget_s: float | None = None
    time_limit_s: float | None = None
    hard_limit_s: float | None = None  # None: derived from time_limit_s, see kill_after_s

    DEFAULT_HARD_LIMIT_S = 900.0

    @property
    def kill_after_s(self) -> float:
        """The wall-clock bound after which a run is killed.

        ``hard_limit_s`` when given; else 1.25 × ``time_limit_s`` + 10 s (the planner's
        own bound is soft: it is checked between decisions); else 900 s.
        """
        if self.hard_limit_s is not None:
            return float(self.hard_limit_s)
        if self.time_limit_s is not None:
            return 1.25 * float(self.time_limit_s) + 10.0
        return self.DEFAULT_HARD_LIMIT_S

    def plan_options(self, seed: int) -> PlanOptions:
        return PlanOptions(seed=seed, workers=self.workers, budget_s=self.budget_s, time_limit_s=self.time_limit_s)


@dataclass
class RunRow:
    """One line of ``runs.csv``.  Numbers that do not apply are ``None`` (empty in CSV)."""

    case: str
    planner: str
    trial: int
    seed: int
    status: str
    solved: bool
    valid: bool | None  # None when no plan came back
    actions: int | None
    push_actions: int | None
    lower_bound: int
    actions_over_bound: float | None
    plan_time_s: float  # the planner's own figure; the wall time up to the kill or crash otherwise
    wall_s: float  # measured around the run by the bench
    robot_time_s: float | None  # the project's robot-time model on the returned plan
    planner_robot_time_s: float | None  # what the plan itself says
    n_objects: int
    plan_path: str
    error: str

    @staticmethod
    def field_names() -> list[str]:
        return [f.name for f in fields(RunRow)]


# ----------------------------------------------------------------------- cases
def collect_cases(paths: Iterable[str | Path]) -> list[BenchCase]:
    """Cases from files and folders (a folder contributes its ``*.json`` remp-scene/1 files).

    A file named explicitly must be a valid case; in a folder, JSON files of another
    format (plans, notes) are skipped.  Raises :class:`InputError` on a broken case, a
    missing path, no case at all, or two cases with the same name.
    """
    out: list[BenchCase] = []
    for p in map(Path, paths):
        if p.is_dir():
            files = sorted(p.glob("*.json"), key=lambda f: natural_key(f.stem))
            explicit = False
        elif p.exists():
            files, explicit = [p], True
        else:
            raise InputError(f"{p}: no such file or folder")
        for f in files:
            doc = read_json(f, SceneFormatError)
            if not explicit and not (isinstance(doc, dict) and doc.get("format") == SCENE_FORMAT):
                log.debug("skipping %s: not a %s document", f, SCENE_FORMAT)
                continue
            scene = validated(scene_from_dict(doc, str(f)), str(f))
            out.append(BenchCase(f.stem, f, scene, action_lower_bound(scene)))
    if not out:
        raise InputError("no remp-scene/1 case among the given paths")
    seen: dict[str, Path] = {}
    for c in out:
        if c.name in seen:
            raise InputError(f"two cases named {c.name!r}: {seen[c.name]} and {c.path}")
        seen[c.name] = c.path
    return out


def natural_key(text: str) -> tuple:
    """Sort key that orders ``4.2`` before ``4.10`` and ``gen-8.1`` before ``gen-10.1``."""
    return tuple((0, int(t), "") if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", text) if t)


# ----------------------------------------------------------------------- one run
def _child(conn, scene: Scene, planner: str, cfg: Config, options: PlanOptions) -> None:
    try:
        os.setsid()  # own process group: a kill on overrun takes the planner's workers too
    except OSError:
        pass
    # Whatever the planner prints goes to stderr: the bench's stdout may be one JSON
    # object.  The plain streams also sidestep any wrapper the parent had installed
    # (a progress display), whose locks a forked child must not touch.
    try:
        os.dup2(2, 1)
    except OSError:
        pass
    sys.stdout = sys.stderr = sys.__stderr__
    t0 = time.perf_counter()
    try:
        plan = plan_scene(scene, planner, cfg, options)
        conn.send(("ok", plan_to_dict(plan), time.perf_counter() - t0))
    except BaseException as e:  # noqa: BLE001 - every failure becomes a row
        conn.send(("error", f"{type(e).__name__}: {e}", traceback.format_exc(), time.perf_counter() - t0))
    finally:
        conn.close()


def _kill_group(proc) -> None:
    """SIGKILL the child's process group (its own and its workers), then the child itself."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass  # the group is gone, or the child died before it made one
    if proc.is_alive():
        proc.kill()


@dataclass(frozen=True)
class _ChildResult:
    message: tuple | None  # what the child sent, None when it sent nothing
    wall_s: float
    exitcode: int | None
    timed_out: bool


def _call_planner(scene: Scene, planner: str, cfg: Config, options: PlanOptions,
                  kill_after_s: float) -> _ChildResult:
    """Run the planner in a forked child, killed after ``kill_after_s`` of wall-clock time."""
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, scene, planner, cfg, options), daemon=False)
    t0 = time.monotonic()
    proc.start()
    send.close()
    msg, timed_out = None, False
    try:
        while True:
            left = t0 + kill_after_s - time.monotonic()
            if left <= 0:
                timed_out = True
                break
            if recv.poll(min(left, 0.25)):
                try:
                    msg = recv.recv()
                except (EOFError, OSError):
                    msg = None  # the child died without answering
                break
            if not proc.is_alive() and not recv.poll(0):
                break
    finally:
        wall = time.monotonic() - t0
        if msg is not None:
            proc.join(timeout=2.0)  # let it exit on its own
        _kill_group(proc)  # the overrunning run, or stray workers of a finished one
        proc.join(timeout=5.0)
        recv.close()
    return _ChildResult(msg, wall, proc.exitcode, timed_out)


def _plan_file(out_dir: Path, planner: str, case: str, seed: int) -> Path:
    safe = re.sub(r"[^A-Za-z0-9_.+-]", "_", planner)
    return out_dir / "plans" / safe / f"{case}.s{seed}.json"


def run_one(case: BenchCase, planner: str, trial: int, seed: int, cfg: Config, options: BenchOptions,
            out_dir: Path) -> RunRow:
    """Plan one case once and judge the result (see the module docstring)."""
    scene = case.scene
    row = RunRow(case.name, planner, trial, seed, Status.CRASHED.value, False, None, None, None,
                 case.lower_bound, None, 0.0, 0.0, None, None, scene.n, "", "")
    res = _call_planner(scene, planner, cfg, options.plan_options(seed), options.kill_after_s)
    msg = res.message
    row.wall_s = round(res.wall_s, 4)
    row.plan_time_s = row.wall_s
    if msg is None:
        if res.timed_out:
            row.status = Status.TIMEOUT.value
            row.error = f"killed after {options.kill_after_s:g} s"
            log.warning("%s on %s (seed %d) timed out", planner, case.name, seed)
        else:
            row.error = f"planner process died (exit code {res.exitcode})"
            log.warning("%s on %s (seed %d): %s", planner, case.name, seed, row.error)
        return row
    if msg[0] == "error":
        row.error = msg[1].splitlines()[0] if msg[1] else "error"
        log.error("%s on %s (seed %d) crashed: %s\n%s", planner, case.name, seed, msg[1], msg[2])
        return row
    _, doc, child_wall = msg
    path = _plan_file(out_dir, planner, case.name, seed)
    write_json(path, doc)
    row.plan_path = str(path)
    try:
        plan = plan_from_dict(doc, str(path))
        verdict = check_plan(scene, plan)
    except (PlanFormatError, KeyError, IndexError, ValueError, TypeError) as e:
        row.status, row.valid, row.error = Status.INVALID.value, False, f"plan cannot be checked: {e}"
        log.error("INVALID plan from %s on %s (seed %d): %s", planner, case.name, seed, row.error)
        return row
    row.plan_time_s = round(plan.plan_time_s, 4) if plan.plan_time_s > 0 else round(child_wall, 4)
    row.actions = plan.n_actions
    row.push_actions = verdict.push_actions
    row.planner_robot_time_s = round(plan.robot_time_s, 3)
    row.robot_time_s = round(RobotTimeModel(scene, cfg.robot_time).plan_time(plan.actions), 3)
    row.valid = verdict.valid
    if not verdict.valid:
        row.status = Status.INVALID.value
        row.error = "; ".join(verdict.errors[:3]) + (f" (+{len(verdict.errors) - 3} more)" if len(verdict.errors) > 3 else "")
    elif plan.solved and not verdict.reached_goal:
        row.status = Status.INVALID.value
        row.error = "plan says solved but does not reach the goal"
    elif verdict.reached_goal:
        row.status, row.solved = Status.SOLVED.value, True
        if not plan.solved:
            log.warning("%s on %s (seed %d): plan reaches the goal but says unsolved", planner, case.name, seed)
        if case.lower_bound > 0:
            row.actions_over_bound = round(plan.n_actions / case.lower_bound, 4)
    else:
        row.status = Status.UNSOLVED.value
    if row.status == Status.INVALID.value:
        log.error("INVALID plan from %s on %s (seed %d): %s", planner, case.name, seed, row.error)
    return row


# ----------------------------------------------------------------------- many runs
def run_bench(cases: Sequence[BenchCase], options: BenchOptions, cfg: Config, out_dir: str | Path,
              on_start: Callable[[BenchCase, str, int], None] | None = None,
              on_row: Callable[[RunRow], None] | None = None) -> list[RunRow]:
    """Every case × trial × planner (planners interleaved per case), rows to ``runs.csv``.

    The CSV is written row by row, so an interrupted benchmark keeps what it did.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[RunRow] = []
    with open(out / "runs.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=RunRow.field_names())
        writer.writeheader()
        for case in cases:
            for trial in range(options.trials):
                seed = options.seed + trial
                for planner in options.planners:
                    if on_start is not None:
                        on_start(case, planner, trial)
                    row = run_one(case, planner, trial, seed, cfg, options, out)
                    rows.append(row)
                    writer.writerow(_csv_dict(row))
                    fh.flush()
                    if on_row is not None:
                        on_row(row)
    return rows


def _csv_dict(row: RunRow) -> dict:
    return {k: ("" if v is None else v) for k, v in asdict(row).items()}


def read_runs(path: str | Path) -> list[RunRow]:
    """Rows back from a ``runs.csv`` (to redo tables or plots without re-running)."""
    types = {f.name: f.type for f in fields(RunRow)}
    rows = []
    with open(path, newline="", encoding="utf-8") as fh:
        for d in csv.DictReader(fh):
            vals = {}
            for k, t in types.items():
                raw = d.get(k, "")
                t = str(t)
                if raw == "" and "None" in t:
                    vals[k] = None
                elif t.startswith("bool"):
                    vals[k] = raw == "True"
                elif t.startswith("int"):
                    vals[k] = int(raw)
                elif t.startswith("float"):
                    vals[k] = float(raw) if raw != "" else math.nan
                else:
                    vals[k] = raw
            rows.append(RunRow(**vals))
    return rows
