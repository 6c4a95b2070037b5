"""Benchmark tables: the paper's Table I per planner, and a per-case table.

The per-case table says what the rows prove of each case's optimum
(:attr:`CaseSummary.optimum`): ``optimal`` (a plan at a proved bound), ``bound B..U``
(the optimum is between the bound and the shortest plan found) or ``gap`` (no plan).
The bound is the larger of the case's lower bound and the corridor bound the rows carry
(:mod:`remp_robot.planning.corridor_bound`).

Which runs each figure averages over (the paper reports robot time and actions of
successful runs):

* ``completion``: solved runs / all runs (timeouts, crashes and invalid plans count
  as failed);
* ``actions_mean``, ``robot_time_mean_s``, ``actions_over_bound``: means over the
  *solved* runs (``None`` when a planner solved nothing); ``actions_over_bound`` is the
  mean of actions ÷ the case's lower bound (cases with a bound of 0 left out);
* ``plan_time_mean_s``, ``plan_time_median_s``, ``plan_time_p90_s`` (the 90th
  percentile, linear between order statistics), ``plan_time_max_s``: over *all* runs; a
  timed-out or crashed run counts with the wall time it ran for (a lower bound on its
  plan time).
"""
from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass

from remp_robot.bench.runner import RunRow, Status, natural_key


@dataclass(frozen=True)
class PlannerSummary:
    planner: str
    runs: int
    solved: int
    unsolved: int
    invalid: int
    timeout: int
    crashed: int
    completion: float
    actions_mean: float | None
    actions_over_bound: float | None
    plan_time_mean_s: float | None
    plan_time_median_s: float | None
    robot_time_mean_s: float | None
    plan_time_p90_s: float | None = None
    plan_time_max_s: float | None = None


@dataclass(frozen=True)
class CaseCell:
    """One planner on one case: solved trials and means over them."""

    trials: int
    solved: int
    actions_mean: float | None
    robot_time_mean_s: float | None
    plan_time_mean_s: float | None


@dataclass(frozen=True)
class CaseSummary:
    case: str
    n_objects: int
    lower_bound: int
    cells: dict[str, CaseCell]
    best_actions: int | None = None  # the shortest solved plan of any planner and seed
    proven_bound: int | None = None  # the corridor bound, where the rows carry it

    @property
    def bound(self) -> int:
        """The best proved bound: no plan of the planner's action model is shorter."""
        return max(self.lower_bound, self.proven_bound or 0)

    @property
    def optimum(self) -> str:
        """What the rows prove of the case's optimum (the fewest actions a plan of the
        planner's action model needs): ``optimal`` when a plan is at the proved bound;
        ``bound B..U`` when it lies between the bound and the shortest plan found;
        ``gap`` when no plan was found."""
        if self.best_actions is None:
            return "gap"
        if self.best_actions <= self.bound:
            return "optimal"
        return f"bound {self.bound}..{self.best_actions}"


def _mean(xs: Sequence[float]) -> float | None:
    return float(statistics.fmean(xs)) if xs else None


def _quantile(xs: Sequence[float], q: float) -> float | None:
    """The ``q`` quantile (``q`` in tenths) of ``xs``, linear between order statistics."""
    if len(xs) < 2:
        return float(xs[0]) if xs else None
    return float(statistics.quantiles(xs, n=10, method="inclusive")[round(10 * q) - 1])


def planner_order(rows: Sequence[RunRow]) -> list[str]:
    """Planners in the order they first appear."""
    return list(dict.fromkeys(r.planner for r in rows))


def summarize(rows: Sequence[RunRow]) -> dict[str, PlannerSummary]:
    out = {}
    for p in planner_order(rows):
        rs = [r for r in rows if r.planner == p]
        ok = [r for r in rs if r.status == Status.SOLVED.value]
        count = {s: sum(r.status == s.value for r in rs) for s in Status}
        times = [r.plan_time_s for r in rs if r.plan_time_s is not None]  # every plan row has one
        out[p] = PlannerSummary(
            planner=p,
            runs=len(rs),
            solved=len(ok),
            unsolved=count[Status.UNSOLVED],
            invalid=count[Status.INVALID],
            timeout=count[Status.TIMEOUT],
            crashed=count[Status.CRASHED],
            completion=len(ok) / len(rs) if rs else 0.0,
            actions_mean=_mean([r.actions for r in ok if r.actions is not None]),
            actions_over_bound=_mean([r.actions_over_bound for r in ok if r.actions_over_bound is not None]),
            plan_time_mean_s=_mean(times),
            plan_time_median_s=float(statistics.median(times)) if times else None,
            robot_time_mean_s=_mean([r.robot_time_s for r in ok if r.robot_time_s is not None]),
            plan_time_p90_s=_quantile(times, 0.9),
            plan_time_max_s=max(times) if times else None,
        )
    return out


def per_case(rows: Sequence[RunRow]) -> list[CaseSummary]:
    planners = planner_order(rows)
    out = []
    for case in sorted({r.case for r in rows}, key=natural_key):
        rs = [r for r in rows if r.case == case]
        solved = [r.actions for r in rs if r.status == Status.SOLVED.value and r.actions is not None]
        proven = [r.proven_bound for r in rs if r.proven_bound is not None]
        out.append(CaseSummary(case, rs[0].n_objects, rs[0].lower_bound,
                               {p: _case_cell([r for r in rs if r.planner == p]) for p in planners},
                               min(solved) if solved else None, max(proven) if proven else None))
    return out


def _case_cell(mine: Sequence[RunRow]) -> CaseCell:
    ok = [r for r in mine if r.status == Status.SOLVED.value]
    return CaseCell(trials=len(mine), solved=len(ok),
                    actions_mean=_mean([r.actions for r in ok if r.actions is not None]),
                    robot_time_mean_s=_mean([r.robot_time_s for r in ok if r.robot_time_s is not None]),
                    plan_time_mean_s=_mean([r.plan_time_s for r in mine]))


# ----------------------------------------------------------------------- text
def fmt(value: float | None, unit: str = "", digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}{unit}"


TABLE_ONE_HEADER = ["planner", "robot time", "completion", "actions", "plan time", "actions ÷ bound",
                    "median plan time", "p90 plan time", "max plan time", "runs",
                    "unsolved/timeout/crashed/invalid"]


def table_one_rows(summaries: dict[str, PlannerSummary]) -> list[list[str]]:
    return [
        [s.planner, fmt(s.robot_time_mean_s, "s"), f"{100 * s.completion:.2f}%", fmt(s.actions_mean),
         fmt(s.plan_time_mean_s, "s"), fmt(s.actions_over_bound), fmt(s.plan_time_median_s, "s"),
         fmt(s.plan_time_p90_s, "s"), fmt(s.plan_time_max_s, "s"), str(s.runs),
         f"{s.unsolved}/{s.timeout}/{s.crashed}/{s.invalid}"]
        for s in summaries.values()
    ]


def per_case_header(planners: Sequence[str]) -> list[str]:
    head = ["case", "objects", "bound", "optimum"]
    for p in planners:
        head += [f"{p} solved", f"{p} actions", f"{p} robot time", f"{p} plan time"]
    return head


def _cell_texts(cell: CaseCell) -> list[str]:
    return [f"{cell.solved}/{cell.trials}", fmt(cell.actions_mean, digits=1), fmt(cell.robot_time_mean_s, "s", 1),
            fmt(cell.plan_time_mean_s, "s", 1)]


def per_case_rows(cases: Sequence[CaseSummary], planners: Sequence[str]) -> list[list[str]]:
    return [[c.case, str(c.n_objects), str(c.lower_bound), c.optimum,
             *(t for p in planners for t in _cell_texts(c.cells[p]))] for c in cases]


def per_case_compact(cases: Sequence[CaseSummary], planners: Sequence[str]) -> tuple[list[str], list[list[str]]]:
    """The per-case table with one column per planner: ``solved/trials actions robot-time plan-time``."""
    return (["case", "objects", "bound", "optimum", *planners],
            [[c.case, str(c.n_objects), str(c.lower_bound), c.optimum,
              *("  ".join(_cell_texts(c.cells[p])) for p in planners)] for c in cases])


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([line(header), "| " + " | ".join("---" for _ in header) + " |", *map(line, rows)])


def summary_markdown(rows: Sequence[RunRow], title: str = "Benchmark") -> str:
    """``summary.md``: Table I, the per-case table, and every failed run that is not 'unsolved'."""
    planners = planner_order(rows)
    summaries = summarize(rows)
    parts = [
        f"# {title}",
        "",
        "Robot time, actions and actions ÷ bound: means over solved runs. Plan times: over all runs "
        "(a timed-out or crashed run counts with the time it ran). Bound: objects not at goal + "
        "minimum feedback vertex set of the dependency graph. Optimum: what the rows prove, with the "
        "corridor bound where they carry it.",
        "",
        "## Table I",
        "",
        markdown_table(TABLE_ONE_HEADER, table_one_rows(summaries)),
        "",
        "## Per case",
        "",
        markdown_table(per_case_header(planners), per_case_rows(per_case(rows), planners)),
    ]
    bad = [r for r in rows if r.status in (Status.INVALID.value, Status.CRASHED.value, Status.TIMEOUT.value)]
    if bad:
        parts += ["", "## Failed runs", "",
                  markdown_table(["case", "planner", "seed", "status", "error"],
                                 [[r.case, r.planner, str(r.seed), r.status.upper() if r.status == "invalid" else r.status,
                                   r.error] for r in bad])]
    return "\n".join(parts) + "\n"
