"""One entry point for every planner: ``plan_scene(scene, "hbfs" | "pmmr", options)``.

Planners register themselves in :data:`PLANNERS` by name (a registry rather than an
if/elif chain), each a function ``(scene, config, options) -> Plan``.
"""
from __future__ import annotations

import enum
import os
from collections.abc import Callable
from dataclasses import dataclass

from pydantic import ValidationError

from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.model.plan import Plan
from remp_robot.model.scene import Scene


class Mode(str, enum.Enum):
    """Receding horizon (decide one action, apply, re-plan) or plan the whole sequence once."""

    RECEDING = "receding"
    ONCE = "once"


@dataclass(frozen=True)
class PlanOptions:
    """What a caller asks of one planning run.  ``None`` means "not given": the
    ``planning`` section of the config decides (see :func:`run_settings`)."""

    seed: int = 0
    workers: int | None = None  # 0 = every core, 1 = in-process
    budget_s: float | None = None  # per decision
    mode: Mode = Mode.RECEDING
    max_actions: int | None = None
    time_limit_s: float | None = None  # bound on the whole run
    #: told the length of each whole plan found while planning (a progress display); in-process only
    on_plan: Callable[[int], None] | None = None


@dataclass(frozen=True)
class RunSettings:
    """:class:`PlanOptions` resolved against the config: every value set and valid."""

    seed: int
    workers: int  # >= 1 processes (1: in-process)
    budget_s: float
    mode: Mode
    max_actions: int
    time_limit_s: float
    on_plan: Callable[[int], None] | None = None

    def found(self, n_actions: int) -> None:
        """A whole plan of ``n_actions`` was found (not necessarily the final one)."""
        if self.on_plan is not None:
            self.on_plan(n_actions)


_WHAT = {"workers": "workers", "budget_s": "budget", "max_actions": "max actions", "time_limit_s": "time limit"}


def run_settings(opts: PlanOptions, cfg: Config) -> RunSettings:
    """Fill the options not given from ``cfg.planning``, checked by the same rules as the
    config's (:class:`~remp_robot.config.PlanningConfig`); raises :class:`InputError` on a
    value no run can use (a budget or time limit of 0 or less, negative workers)."""
    given = {k: getattr(opts, k) for k in _WHAT if getattr(opts, k) is not None}
    try:
        pc = cfg.planning.model_validate({**cfg.planning.model_dump(), **given})
    except ValidationError as e:
        err = e.errors()[0]
        what, why = _WHAT.get(str(err["loc"][0]), err["loc"][0]), err["msg"].replace("Input should be", "must be")
        raise InputError(f"{what} {err.get('input')}: {why}") from None
    n = pc.workers if pc.workers > 0 else (os.cpu_count() or 1)
    return RunSettings(int(opts.seed), n, pc.budget_s, Mode(opts.mode), pc.max_actions, pc.time_limit_s, opts.on_plan)


PlannerFn = Callable[[Scene, Config, PlanOptions], Plan]
PLANNERS: dict[str, PlannerFn] = {}


def register(name: str):
    def deco(fn: PlannerFn) -> PlannerFn:
        PLANNERS[name] = fn
        return fn

    return deco


def _load_builtin() -> None:
    from remp_robot.planning import hbfs, pmmr  # noqa: F401


def planner_names() -> list[str]:
    _load_builtin()
    return sorted(PLANNERS)


def plan_scene(scene: Scene, planner: str, config: Config | None = None,
               options: PlanOptions | None = None) -> Plan:
    """Plan ``scene`` with the named planner; the returned plan is ``remp-plan/1``-ready."""
    _load_builtin()
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r} (valid: {', '.join(sorted(PLANNERS))})")
    return PLANNERS[planner](scene, config or Config(), options or PlanOptions())
