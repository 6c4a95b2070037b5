"""``runs.csv``: one row per run, written as each run finishes, read back to resume.

A benchmark folder holds ``runs.csv`` and ``bench.json`` (the settings that decide a
row's meaning: limits, budget, workers, the full config).  ``--resume`` appends to the
CSV and skips every (case, planner, seed) already in it, whatever its status; it refuses
a folder whose ``bench.json`` says the rows were made with other settings.
"""
from __future__ import annotations

import csv
import enum
import json
import logging
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Callable

from remp_robot.errors import InputError
from remp_robot.model.jsonable import flat

log = logging.getLogger(__name__)

RUNS_CSV = "runs.csv"
SETTINGS_JSON = "bench.json"


class Status(str, enum.Enum):
    SOLVED = "solved"
    UNSOLVED = "unsolved"
    INVALID = "invalid"
    TIMEOUT = "timeout"
    CRASHED = "crashed"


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

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.case, self.planner, self.seed)


def _csv_dict(row: RunRow) -> dict:
    return {k: ("" if v is None else v) for k, v in asdict(row).items()}


def _parse(d: dict[str, str]) -> RunRow:
    vals: dict[str, Any] = {}
    for f in fields(RunRow):
        raw, t = d.get(f.name) or "", str(f.type)
        if raw == "" and "None" in t:
            vals[f.name] = None
        elif t.startswith("bool"):
            vals[f.name] = raw == "True"
        elif t.startswith("int"):
            vals[f.name] = int(raw)
        elif t.startswith("float"):
            vals[f.name] = float(raw) if raw != "" else math.nan
        else:
            vals[f.name] = raw
    return RunRow(**vals)


def read_runs(path: str | Path) -> list[RunRow]:
    """Rows back from a ``runs.csv`` (to redo tables or plots, or to resume)."""
    with open(path, newline="", encoding="utf-8") as fh:
        return [_parse(d) for d in csv.DictReader(fh)]


class RowSink:
    """Appends rows to ``DIR/runs.csv`` one at a time, flushed, so a stop loses no finished row.

    ``resume=False`` starts a new file.  ``resume=True`` keeps the rows there (a last line
    cut short by a kill is dropped first) and exposes them in :attr:`previous`.
    :attr:`rows`: the previous rows, then every row written (each also to ``on_row``).
    """

    def __init__(self, out_dir: str | Path, resume: bool = False, on_row: Callable[[RunRow], None] | None = None):
        self.path = Path(out_dir) / RUNS_CSV
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.on_row = on_row
        self.previous: list[RunRow] = []
        appending = resume and self.path.exists() and self.path.stat().st_size > 0
        if appending:
            _drop_partial_last_line(self.path)
            try:
                self.previous = read_runs(self.path)
            except (ValueError, TypeError, KeyError) as e:
                raise InputError(f"{self.path}: not a runs.csv this bench can resume ({e})") from e
        self._fh = open(self.path, "a" if appending else "w", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._fh, fieldnames=[f.name for f in fields(RunRow)])
        if not appending:
            self._writer.writeheader()
            self._fh.flush()
        self.rows = list(self.previous)

    @property
    def done(self) -> set[tuple[str, str, int]]:
        return {r.key for r in self.previous}

    def write(self, row: RunRow) -> None:
        self._writer.writerow(_csv_dict(row))
        self._fh.flush()
        self.rows.append(row)
        if self.on_row is not None:
            self.on_row(row)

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

