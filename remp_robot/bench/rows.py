"""Result rows: one format for every benchmark (``remp-bench-row/1``), one JSON object a line.

A benchmark folder holds ``rows.jsonl`` (one :class:`Row` per run, written as each run
finishes, failed and timed-out runs included) and ``bench.json`` (the settings that
decide a row's meaning: limits, budget, workers, the full config).  Every row also says
what made it: the command, the commit of the code and the machine, taken at run time.

A row's ``figures`` are checked against the schema of its benchmark
(:data:`FIGURES`): :class:`PlanFigures`, :class:`SimFigures`, :class:`LoopFigures`,
:class:`PerceptionFigures` or :class:`LiveFigures`.  Numbers that do not apply are ``None``.

``--resume`` appends to ``rows.jsonl`` and skips every (case, planner, seed) already in
it, whatever its outcome; it refuses a folder whose ``bench.json`` says the rows were
made with other settings.  The planning benchmark reads its rows back as
:class:`RunRow` (:func:`read_runs`), the shape its tables and plots use.
"""
from __future__ import annotations

import enum
import functools
import json
import logging
import os
import platform
import shlex
import subprocess
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from remp_robot.errors import InputError
from remp_robot.model.jsonable import flat

log = logging.getLogger(__name__)

ROW_FORMAT = "remp-bench-row/1"
ROWS_FILE = "rows.jsonl"
SETTINGS_JSON = "bench.json"
COMMAND_TXT = "command.txt"  # every command that wrote rows into the folder, one a line

Bench = Literal["plan", "sim", "loop", "perception", "live"]
Value = Union[bool, int, float, str, None]


class Status(str, enum.Enum):
    """A run's outcome.  ``solved``: the benchmark's success (a plan that reaches the goal;
    in ``sim`` and ``loop`` every object at its goal in truth; in ``perception`` every object
    found and every pair associated); ``unsolved``: it ran to its end without that;
    ``invalid``: a plan that breaks a rule; ``timeout``: killed at its bound; ``crashed``:
    the run raised or died, or left a process behind."""

    SOLVED = "solved"
    UNSOLVED = "unsolved"
    INVALID = "invalid"
    TIMEOUT = "timeout"
    CRASHED = "crashed"


# ----------------------------------------------------------------------- figures per benchmark
class _Figures(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PlanFigures(_Figures):
    """``bench plan``: one planner call on a case."""

    n_objects: int
    lower_bound: int
    proven_bound: int | None = None  # the corridor bound under the planner's rules, where proved
    valid: bool | None = None  # None when no plan came back
    actions: int | None = None
    push_actions: int | None = None
    actions_over_bound: float | None = None  # solved runs only
    plan_time_s: float  # the planner's own figure; the wall time up to the kill or crash otherwise
    wall_s: float  # measured around the run by the bench
    robot_time_s: float | None = None  # the project's robot-time model on the returned plan
    planner_robot_time_s: float | None = None  # what the plan itself says
    plan_path: str = ""


class SimFigures(_Figures):
    """``bench sim``: an open-loop plan executed in the PyBullet cell, scored by the sim's truth."""

    n_objects: int
    plan_valid: bool | None = None
    actions: int | None = None
    actions_ok: int | None = None
    failed_actions: str = ""  # "index:status;..." of the actions that did not succeed
    at_goal: bool | None = None  # every object within the execution tolerance
    mean_position_error_m: float | None = None
    worst_position_error_m: float | None = None
    mean_angle_error_rad: float | None = None
    worst_angle_error_rad: float | None = None
    robot_time_s: float | None = None  # simulated
    robot_time_model_s: float | None = None  # the motion-time model's prediction
    wall_s: float


class LoopFigures(_Figures):
    """``bench loop``: the whole percept-plan-act loop from a goal photo, scored by the truth."""

    n_objects: int
    lower_bound: int | None = None
    at_goal: bool  # every object within the execution tolerance of its goal, in truth
    loop_says_at_goal: bool | None = None
    actions: int | None = None
    open_loop_actions: int | None = None  # the open-loop plan's length, same case and seed
    replans: int | None = None
    failed_actions: int | None = None
    robot_time_s: float | None = None
    wall_s: float
    look_s: float | None = None  # the loop's own time: every look with its perception
    plan_s: float | None = None  # every plan, the first included
    first_plan_s: float | None = None
    replan_max_s: float | None = None  # the longest plan after the first
    worst_object: str = ""
    worst_position_error_m: float | None = None
    worst_angle_error_rad: float | None = None
    turned: str = ""  # objects judged by their goal footprint turned (an outline a turn hardly changes, no print)
    stopped: str = ""  # the loop's own reason when it stopped early


class PerceptionFigures(_Figures):
    """``bench perception``: the start and goal frames of a case perceived and scored by the truth."""

    n_objects: int
    detected: int
    of: int  # true objects over both frames
    extra: int
    mis_associations: int
    lookalike_swaps: int
    worst_position_error_m: float | None = None
    worst_angle_error_rad: float | None = None
    assoc_worst_angle_error_rad: float | None = None
    perceive_s: float | None = None  # mean time of one ``perceive`` over the case's frames
    wall_s: float | None = None


class LiveFigures(_Figures):
    """``tools/live_overhead.py``: one ``demo`` as one variant (``no_record``, ``record``,
    ``record_live``: recording with ``--live`` and a viewer subscribed to every channel,
    ``record_live_decoding``: the viewer also decodes every message)."""

    wall_s: float
    cpu_s: float  # the demo's own user + system time
    session_mb: float | None = None
    received: int = 0  # messages the viewer decoded
    writer_s: float | None = None  # recording's own time on the run's threads (the session's recording_s)
    arm_frames_s: float | None = None  # the arm sampler thread's time
    server_s: float | None = None  # CPU time of the live server's threads (the SDK's sends to the viewer)
    beside: str | None = None  # --paired: the variant that ran at the same time on the other core
    beside_wall_s: float | None = None  # and its wall time


FIGURES: dict[str, type[_Figures]] = {"plan": PlanFigures, "sim": SimFigures, "loop": LoopFigures,
                                      "perception": PerceptionFigures, "live": LiveFigures}


class Row(BaseModel):
    """One run of a benchmark, whatever happened (``remp-bench-row/1``)."""

    model_config = ConfigDict(extra="forbid")

    format: Literal["remp-bench-row/1"] = ROW_FORMAT
    bench: Bench
    case: str
    planner: str = ""  # the variant a table groups by: a planner, or a perception condition
    trial: int = 0
    seed: int = 0
    outcome: Status
    error: str = ""  # why it failed, in one line
    figures: dict[str, Value] = Field(default_factory=dict)
    settings: dict[str, Value] = Field(default_factory=dict)  # what the folder's runs share (bench.json)
    commit: str = ""
    machine: str = ""
    host: str = ""  # where the run ran, when not the machine of the command (Ray)
    command: str = ""
    finished: str = ""  # ISO time, UTC

    @model_validator(mode="after")
    def _figures_fit(self) -> Row:
        FIGURES[self.bench].model_validate(self.figures)
        return self

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.case, self.planner, self.seed)

    @property
    def ok(self) -> bool:
        return self.outcome == Status.SOLVED

    def fig(self, name: str) -> Any:
        return self.figures.get(name)


# ----------------------------------------------------------------------- provenance
@functools.lru_cache(maxsize=None)
def commit() -> str:
    """The code's commit (short hash, ``+dirty`` with uncommitted changes to tracked files), or ""."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short=10", "HEAD"], cwd=here, capture_output=True, text=True,
                              timeout=10)
        if head.returncode != 0:
            return ""
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


@functools.lru_cache(maxsize=None)
def machine() -> str:
    """The machine in words: OS and architecture, CPUs this process may use, memory, Python."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 0
    try:
        mem = f", {os.sysconf('SC_PHYS_PAGES') * os.sysconf('SC_PAGE_SIZE') / 2 ** 30:.0f} GiB"
    except (AttributeError, OSError, ValueError):
        mem = ""
    return f"{platform.system()} {platform.machine()}, {cpus} CPUs{mem}, Python {platform.python_version()}"


def this_command(argv: list[str] | None = None) -> str:
    """The command line that is running, as ``remp-robot ...`` when it is this CLI."""
    argv = list(sys.argv if argv is None else argv)
    if argv and (argv[0].endswith("remp-robot") or argv[0].endswith("__main__.py") or argv[0] == "-m"):
        argv = ["remp-robot", *argv[1:]]
    return shlex.join(argv)


@dataclass(frozen=True)
class RowContext:
    """What every row of one benchmark command shares: settings, command, commit, machine."""

    bench: str
    settings: dict[str, Any]
    command: str = ""
    commit: str = ""
    machine: str = ""

    @classmethod
    def here(cls, bench: str, settings: dict[str, Any], command: str | None = None) -> RowContext:
        return cls(bench, settings, this_command() if command is None else command, commit(), machine())

    def row(self, *, case: str, outcome: Status | str, figures: dict[str, Any], planner: str = "", trial: int = 0,
            seed: int = 0, error: str = "", host: str = "") -> Row:
        return Row(bench=self.bench, case=case, planner=planner, trial=trial, seed=seed, outcome=Status(outcome),
                   error=error, figures=figures, settings=row_settings(self.settings), commit=self.commit,
                   machine=self.machine, host=host, command=self.command,
                   finished=datetime.now(timezone.utc).isoformat(timespec="seconds"))


def row_settings(settings: dict[str, Any]) -> dict[str, Value]:
    """The settings a row carries: every plain value of ``bench.json`` but the full config."""
    return {k: v for k, v in settings.items() if k != "config" and isinstance(v, (bool, int, float, str, type(None)))}


# ----------------------------------------------------------------------- the plan bench's view
@dataclass
class RunRow:
    """One planning run as the Table I code reads it (a ``plan`` :class:`Row`, flat)."""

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
    plan_time_s: float
    wall_s: float
    robot_time_s: float | None
    planner_robot_time_s: float | None
    n_objects: int
    plan_path: str
    error: str
    host: str = ""
    proven_bound: int | None = None  # no plan of the planner's action model is shorter

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.case, self.planner, self.seed)


_HEAD = ("case", "planner", "trial", "seed", "status", "solved", "error", "host")


def plan_row(run: RunRow, ctx: RowContext) -> Row:
    figures = {k: v for k, v in asdict(run).items() if k not in _HEAD}
    return ctx.row(case=run.case, planner=run.planner, trial=run.trial, seed=run.seed, outcome=run.status,
                   figures=figures, error=run.error, host=run.host)


def as_run(row: Row) -> RunRow:
    """A ``plan`` row as :class:`RunRow`."""
    if row.bench != "plan":
        raise ValueError(f"{row.case}: a {row.bench} row, not a plan row")
    f = PlanFigures.model_validate(row.figures)
    return RunRow(row.case, row.planner, row.trial, row.seed, row.outcome.value, row.ok, f.valid, f.actions,
                  f.push_actions, f.lower_bound, f.actions_over_bound, f.plan_time_s, f.wall_s, f.robot_time_s,
                  f.planner_robot_time_s, f.n_objects, f.plan_path, row.error, row.host, f.proven_bound)


# ----------------------------------------------------------------------- files
def rows_path(path: str | Path) -> Path:
    """``DIR/rows.jsonl`` for a folder, the path itself for a file."""
    p = Path(path)
    return p / ROWS_FILE if p.is_dir() or p.suffix != ".jsonl" else p


def read_rows(path: str | Path) -> list[Row]:
    """Every row of a folder's ``rows.jsonl`` (or of the file given), checked against the schema."""
    p = rows_path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except OSError as e:
        raise InputError(f"{p}: cannot read ({e.strerror or e})") from e
    out = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            out.append(Row.model_validate_json(line))
        except ValidationError as e:
            first = e.errors()[0]
            where = ".".join(str(x) for x in first["loc"])
            raise InputError(f"{p}:{n}: not a {ROW_FORMAT} row ({where}: {first['msg']})") from e
    return out


def read_runs(path: str | Path) -> list[RunRow]:
    """The ``plan`` rows of a folder (or file) as :class:`RunRow` (to redo tables or plots)."""
    return [as_run(r) for r in read_rows(path) if r.bench == "plan"]


def _line(row: Row) -> str:
    return row.model_dump_json() + "\n"


class RowSink:
    """Appends rows to ``DIR/rows.jsonl`` one at a time, flushed, so a stop loses no finished row.

    ``resume=False`` starts a new file.  ``resume=True`` keeps the rows there (a last line
    cut short by a kill is dropped first) and exposes them in :attr:`previous`.
    :attr:`rows`: the previous rows, then every row written (each also to ``on_row``).
    ``context`` turns a :class:`RunRow` given to :meth:`write` into a :class:`Row`.
    """

    def __init__(self, out_dir: str | Path, resume: bool = False, on_row: Callable[[Row], None] | None = None,
                 context: RowContext | None = None):
        self.path = Path(out_dir) / ROWS_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.on_row = on_row
        self.context = context or RowContext("plan", {})
        self.previous: list[Row] = []
        appending = resume and self.path.exists() and self.path.stat().st_size > 0
        if appending:
            _drop_partial_last_line(self.path)
            self.previous = read_rows(self.path)
        self._fh = open(self.path, "a" if appending else "w", encoding="utf-8")
        self.rows: list[Row] = list(self.previous)
        self._note_command(appending)

    def _note_command(self, appending: bool) -> None:
        """``DIR/command.txt``: the commands that made the folder's rows (a resume adds its own)."""
        if not self.context.command:
            return
        path = self.path.parent / COMMAND_TXT
        known = path.read_text(encoding="utf-8").splitlines() if appending and path.exists() else []
        if self.context.command not in known:
            path.write_text("".join(f"{c}\n" for c in [*known, self.context.command]), encoding="utf-8")

    @property
    def done(self) -> set[tuple[str, str, int]]:
        return {r.key for r in self.previous}

    def write(self, row: Row | RunRow) -> Row:
        if isinstance(row, RunRow):
            row = plan_row(row, self.context)
        self._fh.write(_line(row))
        self._fh.flush()
        self.rows.append(row)
        if self.on_row is not None:
            self.on_row(row)
        return row

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> RowSink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _drop_partial_last_line(path: Path) -> None:
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        log.warning("%s: dropping a last line cut short (%d bytes)", path, len(data) - cut)
        with open(path, "r+b") as fh:
            fh.truncate(cut)


def check_settings(out_dir: str | Path, settings: dict[str, Any], resume: bool) -> None:
    """Write ``bench.json``; on resume, first refuse when the folder's rows used other settings."""
    path = Path(out_dir) / SETTINGS_JSON
    if resume and path.exists():
        try:
            before = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise InputError(f"{path}: cannot read ({e})") from e
        a, b = flat(before), flat(settings)
        changed = [f"{k}: {a.get(k)!r} then, {b.get(k)!r} now" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        if changed:
            more = [f"+{len(changed) - 3} more"] if len(changed) > 3 else []
            raise InputError(f"--resume {Path(out_dir)}: its rows were made with other settings "
                             f"({', '.join(changed[:3] + more)}); use a new --out")
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(settings, indent=1, sort_keys=True, default=str) + "\n", encoding="utf-8")

