"""Tables from result rows: ``bench summary DIR...`` and ``bench compare DIR...``.

Each folder's rows give one table per benchmark in it (the ``plan`` rows Table I and a
per-case table; ``sim``, ``loop``, ``perception`` and ``live`` rows a table per planner,
condition or variant, and every failed run with its reason).  ``compare`` puts folders side by
side: every folder's rows under its name (``NAME=DIR`` to choose it), optionally only
the (case, seed) pairs that every folder has.
"""
from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from remp_robot.bench.rows import Row, as_run, read_rows
from remp_robot.bench.runner import natural_key
from remp_robot.bench.table import (
    TABLE_ONE_HEADER, fmt, markdown_table, per_case, per_case_compact, summarize, table_one_rows,
)


@dataclass
class Table:
    title: str
    header: list[str]
    rows: list[list[str]]
    folder: str = ""
    bench: str = ""

    def to_json(self) -> dict:
        return {"title": self.title, "folder": self.folder, "bench": self.bench, "header": self.header,
                "rows": self.rows}


@dataclass
class ResultSet:
    name: str
    rows: list[Row]
    tables: list[Table] = field(default_factory=list)
    note: str = ""  # the folder's NOTE.md: what the rows cannot say (the load a set ran under)


def load_notes(folders: Sequence[str | Path]) -> dict[str, str]:
    """Each folder's ``NOTE.md`` (stripped), by folder name, where there is one."""
    out = {}
    for folder in map(Path, folders):
        note = folder / "NOTE.md"
        if note.is_file():
            out[folder.name] = note.read_text(encoding="utf-8").strip()
    return out


def load(specs: Sequence[str | Path]) -> dict[str, list[Row]]:
    """``DIR`` or ``NAME=DIR`` → the folder's rows, by name (the folder's name by default)."""
    out: dict[str, list[Row]] = {}
    for spec in map(str, specs):
        name, sep, folder = spec.rpartition("=")
        if not sep or not name:
            name, folder = Path(spec).name, spec
        out[name] = read_rows(folder)
    return out


def _pct(k: int, n: int) -> str:
    return f"{k}/{n}" if n else "–"


def _med(xs: list[float]) -> float | None:
    return float(statistics.median(xs)) if xs else None


def _mean(xs: list[float]) -> float | None:
    return float(statistics.fmean(xs)) if xs else None


def _mm(v: float | None) -> str:
    return "–" if v is None else f"{1e3 * v:.2f} mm"


def _deg(v: float | None) -> str:
    return "–" if v is None else f"{math.degrees(v):.2f}°"


def _max(rows: Sequence[Row], key: str) -> float | None:
    vals = [r.fig(key) for r in rows if r.fig(key) is not None]
    return max(vals) if vals else None


def _vals(rows: Sequence[Row], key: str) -> list[float]:
    return [r.fig(key) for r in rows if r.fig(key) is not None]


def _groups(rows: Sequence[Row]) -> dict[str, list[Row]]:
    out: dict[str, list[Row]] = {}
    for r in rows:
        out.setdefault(r.planner, []).append(r)
    return out


def _failed(rows: Sequence[Row], name: str, bench: str) -> list[Table]:
    bad = sorted((r for r in rows if not r.ok), key=lambda r: (r.planner, natural_key(r.case), r.seed))
    if not bad:
        return []
    return [Table(f"{name}: failed runs", ["case", "planner", "seed", "outcome", "reason"],
                  [[r.case, r.planner, str(r.seed), r.outcome.value, r.error] for r in bad], name, bench)]


def plan_tables(name: str, rows: Sequence[Row]) -> list[Table]:
    runs = [as_run(r) for r in rows]
    planners = list(dict.fromkeys(r.planner for r in runs))
    head, body = per_case_compact(per_case(runs), planners)
    bad = [r for r in rows if r.outcome.value in ("invalid", "crashed", "timeout")]
    return [Table(f"{name}: Table I", TABLE_ONE_HEADER, table_one_rows(summarize(runs)), name, "plan"),
            Table(f"{name}: per case (solved/trials, actions, robot time, plan time)", head, body, name, "plan"),
            *(_failed(bad, name, "plan") if bad else [])]


def sim_tables(name: str, rows: Sequence[Row]) -> list[Table]:
    body = []
    for p, rs in _groups(rows).items():
        body.append([p, str(len(rs)), _pct(sum(r.ok for r in rs), len(rs)),
                     _pct(sum(bool(r.fig("at_goal")) for r in rs), len(rs)),
                     _mm(_mean(_vals(rs, "mean_position_error_m"))), _mm(_max(rs, "worst_position_error_m")),
                     _deg(_max(rs, "worst_angle_error_rad")), fmt(_mean(_vals(rs, "robot_time_s")), " s", 1),
                     fmt(_mean(_vals(rs, "robot_time_model_s")), " s", 1)])
    head = ["planner", "runs", "every action ok and at goal", "at goal", "mean position error",
            "worst position error", "worst angle error", "robot time (sim)", "robot time (model)"]
    return [Table(f"{name}: plans executed in the sim", head, body, name, "sim"), *_failed(rows, name, "sim")]


def loop_tables(name: str, rows: Sequence[Row]) -> list[Table]:
    body = []
    for p, rs in _groups(rows).items():
        pairs = [(r.fig("actions"), r.fig("open_loop_actions")) for r in rs if r.ok]
        pairs = [(a, b) for a, b in pairs if a is not None and b is not None]
        within = sum(a <= b + 1 for a, b in pairs)
        over = sum(a > 2 * b for a, b in pairs)
        settings = rs[0].settings
        own = [(r.fig("look_s") + r.fig("plan_s")) / r.fig("robot_time_s") for r in rs
               if r.fig("look_s") is not None and r.fig("plan_s") is not None and r.fig("robot_time_s")]
        body.append([p, str(settings.get("backend", "")), str(settings.get("appearance", "")), str(len(rs)),
                     _pct(sum(r.ok for r in rs), len(rs)), fmt(_mean(_vals([r for r in rs if r.ok], "actions")),
                                                               digits=2),
                     _pct(within, len(pairs)), str(over), fmt(_mean(_vals(rs, "replans")), digits=2),
                     fmt(_med(_vals(rs, "robot_time_s")), " s", 1), fmt(_med(_vals(rs, "wall_s")), " s", 1),
                     fmt(None if not own else 100 * _med(own), " %", 0), fmt(_max(rs, "replan_max_s"), " s", 1),
                     str(sum(bool(r.fig("turned")) for r in rs)),
                     _mm(_max([r for r in rs if r.ok], "worst_position_error_m")),
                     _deg(_max([r for r in rs if r.ok], "worst_angle_error_rad"))])
    head = ["planner", "backend", "appearance", "runs", "at goal in truth", "actions (at goal)",
            "within +1 of open loop", "over 2 × open loop", "replans", "robot time (median)", "wall (median)",
            "looking and planning ÷ robot time (median)", "longest replan",
            "runs judged by a footprint turned (no print)", "worst position error (at goal)", "worst angle error (at goal)"]
    return [Table(f"{name}: the closed loop", head, body, name, "loop"), *_failed(rows, name, "loop")]


def perception_tables(name: str, rows: Sequence[Row]) -> list[Table]:
    body = []
    for p, rs in _groups(rows).items():
        det, of = sum(r.fig("detected") or 0 for r in rs), sum(r.fig("of") or 0 for r in rs)
        flips = sum((r.fig("assoc_worst_angle_error_rad") or 0) > math.pi / 2 for r in rs)
        body.append([p, str(len(rs)), _pct(det, of), str(sum(r.fig("extra") or 0 for r in rs)),
                     str(sum(r.fig("mis_associations") or 0 for r in rs)),
                     str(sum(r.fig("lookalike_swaps") or 0 for r in rs)),
                     _mm(_max(rs, "worst_position_error_m")), _deg(_max(rs, "worst_angle_error_rad")), str(flips),
                     fmt(_mean(_vals(rs, "perceive_s")), " s", 2)])
    head = ["condition", "cases", "objects found", "extra", "mis-associations", "look-alike swaps",
            "worst position error", "worst angle error", "cases with a flipped association", "perceive (mean)"]
    return [Table(f"{name}: perception", head, body, name, "perception"), *_failed(rows, name, "perception")]


def live_tables(name: str, rows: Sequence[Row]) -> list[Table]:
    """Per variant the median wall and CPU time of a ``demo`` and what it adds to ``no_record``'s,
    and recording's own time measured inside each run (the recorder's, the arm sampler's and
    the live server's threads', ``writer_s + arm_frames_s + server_s``) as a share of that
    run's wall time: the machine's speed, which drifts between runs by more than recording
    costs, cancels in it; and for
    ``--paired`` rows (run at the same time as a ``no_record`` demo on the other core) the
    wall time over that demo's."""
    groups = _groups(rows)
    base = groups.get("no_record", [])
    base_wall, base_cpu = _med(_vals(base, "wall_s")), _med(_vals(base, "cpu_s"))

    def over(v: float | None, b: float | None) -> str:
        return f"{100 * (v / b - 1):+.1f} %" if v is not None and b else "–"

    def own(r: Row) -> float | None:  # recording's own time in a run, a share of that run's wall time
        f = r.figures
        if f.get("writer_s") is None or not f.get("wall_s"):
            return None
        return 100 * (f["writer_s"] + (f.get("arm_frames_s") or 0.0) + (f.get("server_s") or 0.0)) / f["wall_s"]

    def beside(r: Row) -> float | None:  # --paired: wall time over the no_record demo's run at the same time
        f = r.figures
        return (100 * (f["wall_s"] / f["beside_wall_s"] - 1) if f.get("beside") == "no_record"
                and f.get("beside_wall_s") and f.get("wall_s") else None)

    body = []
    for p, rs in groups.items():
        wall, cpu = _med(_vals(rs, "wall_s")), _med(_vals(rs, "cpu_s"))
        shares = [v for v in map(own, rs) if v is not None]
        pairs = [v for v in map(beside, rs) if v is not None]
        body.append([p, str(len(rs)), _pct(sum(r.ok for r in rs), len(rs)), fmt(wall, " s", 1),
                     "" if p == "no_record" else over(wall, base_wall), fmt(cpu, " s", 1),
                     "" if p == "no_record" else over(cpu, base_cpu),
                     f"{_med(shares):.1f} % ({max(shares):.1f} %)" if shares else "–",
                     f"{_med(pairs):+.1f} % ({min(pairs):+.1f} .. {max(pairs):+.1f} %)" if pairs else "–",
                     fmt(_max(rs, "session_mb"), " MB", 1), fmt(_med(_vals(rs, "received")), digits=0)])
    head = ["variant", "runs", "demo at goal", "wall (median)", "wall added", "CPU (median)", "CPU added",
            "recording's and the server's own time ÷ wall (median, largest)",
            "wall over the no_record demo beside it (median, range)", "session (largest)",
            "messages to the viewer (median)"]
    return [Table(f"{name}: what recording and the live view add to a demo", head, body, name, "live"),
            *_failed(rows, name, "live")]


TABLES = {"plan": plan_tables, "sim": sim_tables, "loop": loop_tables, "perception": perception_tables,
          "live": live_tables}


def tables(name: str, rows: Sequence[Row]) -> list[Table]:
    out = []
    for bench in dict.fromkeys(r.bench for r in rows):
        out += TABLES[bench](name, [r for r in rows if r.bench == bench])
    return out


def summary(sets: dict[str, list[Row]], notes: dict[str, str] | None = None) -> list[ResultSet]:
    notes = notes or {}
    return [ResultSet(name, rows, tables(name, rows), notes.get(name, "")) for name, rows in sets.items()]


def common_runs(sets: dict[str, list[Row]]) -> dict[str, list[Row]]:
    """Only the (case, seed) pairs present in every set."""
    keys = [{(r.case, r.seed) for r in rows} for rows in sets.values()]
    shared = set.intersection(*keys) if keys else set()
    return {n: [r for r in rows if (r.case, r.seed) in shared] for n, rows in sets.items()}


def compare(sets: dict[str, list[Row]], common: bool = False) -> list[Table]:
    """The sets side by side: each set's rows with its name as their planner."""
    if common:
        sets = common_runs(sets)
    merged = [r.model_copy(update={"planner": name if len({x.planner for x in rows}) == 1 else f"{name}/{r.planner}"})
              for name, rows in sets.items() for r in rows]
    return tables("compare", merged)


def _provenance(rows: Sequence[Row]) -> list[str]:
    commands = list(dict.fromkeys(r.command for r in rows if r.command))
    commits = list(dict.fromkeys(r.commit for r in rows if r.commit))
    machines = list(dict.fromkeys(r.machine for r in rows if r.machine))
    lines = [f"- made by: `{c}`" for c in commands]
    if commits:
        lines.append(f"- code: {', '.join(f'`{c}`' for c in commits)}")
    if machines:
        lines.append(f"- machine: {'; '.join(machines)}")
    return lines


def markdown(sets: Sequence[ResultSet], header: str = "") -> str:
    parts = [header] if header else []
    for s in sets:
        parts += [f"## {s.name}", "", f"{len(s.rows)} rows.", "", *_provenance(s.rows), ""]
        parts += [s.note, ""] if s.note else []
        parts += [tables_markdown(s.tables, in_set=True)] if s.tables else []
    return "\n".join(parts).rstrip() + "\n"


def tables_markdown(ts: Sequence[Table], in_set: bool = False) -> str:
    """Each table under a heading of its title (``in_set``: less the set's name before ``: ``)."""
    parts = []
    for t in ts:
        parts += [f"### {(t.title.partition(': ')[2] or t.title) if in_set else t.title}", "",
                  markdown_table(t.header, t.rows), ""]
    return "\n".join(parts).rstrip() + "\n"


RESULTS_HEADER = ("# Results\n\nGenerated from the rows under `docs/results/` by\n"
                  "`remp-robot bench summary docs/results/* --markdown > docs/results.md`; do not edit by hand. "
                  "How each set was made, and how to reproduce it: [benchmarks.md](benchmarks.md).\n")
