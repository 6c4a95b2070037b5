"""Benchmark runs: every (case, planner, trial) planned in its own process, hard-bounded.

Each run is one planner call in a child process of its own, killed whole (the planner's
workers included) at its wall-clock bound; see :mod:`remp_robot.bench.isolation`.  Runs
go one after another here (:func:`run_bench`), or as Ray tasks on a cluster
(:mod:`remp_robot.bench.ray_pool`).  A run always yields a :class:`RunRow`, whatever
happened:

* ``solved``: the plan is valid and reaches the goal (per the project's checker);
* ``unsolved``: the plan is valid but does not reach the goal;
* ``invalid``: the plan breaks a rule of ``remp-plan/1``, or claims to be solved but
  does not reach the goal; it counts as failed and is logged as an error;
* ``timeout``: the child was killed at the hard bound;
* ``crashed``: the planner raised, the child died without answering, the run left a
  process behind in its process group or session after it ended, or (Ray) the worker
  or node running it was lost.

Plans are checked where the bench runs, with
:func:`remp_robot.geometry.plan_check.check_plan` on the plan as it is written to disk
(after rounding).  Rows go to ``rows.jsonl`` as runs finish (:class:`RowSink`), so a
stopped benchmark keeps every finished row, and ``resume`` skips rows already there.
"""
from __future__ import annotations

import dataclasses
import logging
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from remp_robot.bench.isolation import ChildResult, call_forked
from remp_robot.bench.rows import RowContext, RowSink, RunRow, Status, as_run, check_settings, read_runs
from remp_robot.config import Config
from remp_robot.errors import InputError, PlanFormatError, SceneFormatError
from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.scene_rules import validated
from remp_robot.model.io import SCENE_FORMAT, plan_from_dict, read_json, scene_from_dict, write_json
from remp_robot.model.scene import Scene
from remp_robot.planning.api import PlanOptions
from remp_robot.planning.context import planner_model
from remp_robot.planning.costs import RobotTimeModel
from remp_robot.planning.corridor_bound import corridor_bound
from remp_robot.planning.lower_bound import action_lower_bound

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BenchCase:
    """One case of a benchmark: its name (the file stem), scene and action lower bound;
    ``proven_bound``, the corridor bound under the planner's rules, where it was proved
    (:func:`with_proven_bounds`)."""

    name: str
    path: Path
    scene: Scene
    lower_bound: int
    proven_bound: int | None = None


@dataclass(frozen=True)
class BenchOptions:
    planners: tuple[str, ...]
    trials: int = 1
    seed: int = 0  # trial t runs with seed + t, for every planner and case
    workers: int | None = None  # None: the config's planning.workers decides (0 = every core)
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

    def plan_options(self, seed: int, workers: int | None = None) -> PlanOptions:
        return PlanOptions(seed=seed, workers=self.workers if workers is None else workers, budget_s=self.budget_s,
                           time_limit_s=self.time_limit_s)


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


def with_proven_bounds(cases: Sequence[BenchCase], cfg: Config) -> list[BenchCase]:
    """The cases with their corridor bounds (:mod:`remp_robot.planning.corridor_bound`)
    under the planner's rules of ``cfg``: no plan of the planner has fewer actions."""
    out = []
    for c in cases:
        b = corridor_bound(planner_model(c.scene, cfg))
        log.info("%s: lower bound %d, corridor bound %d%s", c.name, c.lower_bound, b.bound,
                 f" ({b.stopped})" if b.stopped else "")
        out.append(dataclasses.replace(c, proven_bound=max(b.bound, c.lower_bound)))
    return out


def natural_key(text: str) -> tuple:
    """Sort key that orders ``4.2`` before ``4.10`` and ``gen-8.1`` before ``gen-10.1``."""
    return tuple((0, int(t), "") if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", text) if t)


@dataclass(frozen=True)
class Job:
    """One run to do: trial ``t`` of a case with a planner (or a variant), seeded ``seed + t``."""

    case: BenchCase
    planner: str
    trial: int
    seed: int
    on_ray: bool = False  # children are spawned, not forked, inside a Ray worker

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.case.name, self.planner, self.seed)

    @property
    def start(self) -> str:
        return "spawn" if self.on_ray else "fork"


def every_run(cases: Sequence[BenchCase], planners: Sequence[str], trials: int, seed: int,
              done: set[tuple[str, str, int]] = frozenset()) -> list[Job]:
    """Every case × trial × planner (planners interleaved per case), less the ``done`` keys."""
    every = (Job(c, p, t, seed + t) for c in cases for t in range(trials) for p in planners)
    return [job for job in every if job.key not in done]


def jobs(cases: Sequence[BenchCase], options: BenchOptions,
         done: set[tuple[str, str, int]] = frozenset()) -> list[Job]:
    return every_run(cases, options.planners, options.trials, options.seed, done)


def settings(options: BenchOptions, cfg: Config) -> dict[str, Any]:
    """What decides a row's meaning (``bench.json``); planners, trials and cases may grow on resume."""
    return {"bench": "plan", "budget_s": options.budget_s, "time_limit_s": options.time_limit_s,
            "kill_after_s": options.kill_after_s, "workers": options.workers,
            "config": cfg.model_dump(mode="json")}


# ----------------------------------------------------------------------- one run
def _plan_file(out_dir: Path, planner: str, case: str, seed: int) -> Path:
    safe = re.sub(r"[^A-Za-z0-9_.+-]", "_", planner)
    return out_dir / "plans" / safe / f"{case}.s{seed}.json"


def empty_row(job: Job, error: str = "", wall_s: float = 0.0) -> RunRow:
    """A ``crashed`` row with nothing measured but the wall time (the start of every row)."""
    return RunRow(job.case.name, job.planner, job.trial, job.seed, Status.CRASHED.value, False, None, None, None,
                  job.case.lower_bound, None, round(wall_s, 4), round(wall_s, 4), None, None, job.case.scene.n,
                  "", error, proven_bound=job.case.proven_bound)


def judge(job: Job, res: ChildResult, cfg: Config, options: BenchOptions, out_dir: str | Path) -> RunRow:
    """The row of one finished run: its plan written to ``out_dir/plans/`` and checked."""
    row = _judge(job, res, cfg, options, Path(out_dir))
    row.host = res.host
    if res.left_behind and row.status != Status.TIMEOUT.value:
        note = f"left {res.left_behind} behind after it ended"
        if row.status in (Status.SOLVED.value, Status.UNSOLVED.value):
            row.status, row.solved = Status.CRASHED.value, False
        row.error = note + (f"; {row.error}" if row.error else "")
        log.error("%s on %s (seed %d) %s", job.planner, job.case.name, job.seed, note)
    return row


def _judge(job: Job, res: ChildResult, cfg: Config, options: BenchOptions, out_dir: Path) -> RunRow:
    case, planner, seed, scene = job.case, job.planner, job.seed, job.case.scene
    row = empty_row(job, wall_s=res.wall_s)
    msg = res.message
    where = f" on {res.host}" if res.host else ""
    if msg is None:
        if res.timed_out:
            row.status = Status.TIMEOUT.value
            row.error = f"killed after {options.kill_after_s:g} s"
            log.warning("%s on %s (seed %d) timed out", planner, case.name, seed)
        else:
            row.error = f"planner process died (exit code {res.exitcode}){where}"
            log.warning("%s on %s (seed %d): %s", planner, case.name, seed, row.error)
        return row
    if msg[0] == "error":
        row.error = msg[1].splitlines()[0] if msg[1] else "error"
        log.error("%s on %s (seed %d) crashed%s: %s\n%s", planner, case.name, seed, where, msg[1], msg[2])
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


def run_one(case: BenchCase, planner: str, trial: int, seed: int, cfg: Config, options: BenchOptions,
            out_dir: Path) -> RunRow:
    """Plan one case once, in a forked child, and judge the result."""
    job = Job(case, planner, trial, seed)
    return judge(job, call_forked(case.scene, planner, cfg, options.plan_options(seed), options.kill_after_s),
                 cfg, options, out_dir)


# ----------------------------------------------------------------------- many runs
def run_bench(cases: Sequence[BenchCase], options: BenchOptions, cfg: Config, out_dir: str | Path,
              on_start: Callable[[BenchCase, str, int], None] | None = None,
              on_row: Callable | None = None, resume: bool = False, command: str | None = None) -> list[RunRow]:
    """Every case × trial × planner, one after another; rows to ``rows.jsonl`` as they finish.

    ``resume``: keep the folder's rows and skip their (case, planner, seed).  Returns the
    rows of the folder: those kept, then the new ones.
    """
    out = Path(out_dir)
    meaning = settings(options, cfg)
    check_settings(out, meaning, resume)
    with RowSink(out, resume, on_row, RowContext.here("plan", meaning, command)) as sink:
        for job in jobs(cases, options, sink.done):
            if on_start is not None:
                on_start(job.case, job.planner, job.trial)
            sink.write(run_one(job.case, job.planner, job.trial, job.seed, cfg, options, out))
    return [as_run(r) for r in sink.rows if r.bench == "plan"]
