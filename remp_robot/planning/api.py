"""One entry point for every planner: ``plan_scene(scene, "hbfs" | "pmmr", options)``.

Planners register themselves in :data:`PLANNERS` by name (a registry rather than an
if/elif chain), each a function ``(scene, config, options) -> Plan``.
"""
from __future__ import annotations

import enum
import os
from collections.abc import Callable
from dataclasses import dataclass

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


@dataclass(frozen=True)
class RunSettings:
    """:class:`PlanOptions` resolved against the config: every value set and valid."""

    seed: int
    workers: int  # >= 1 processes (1: in-process)
    budget_s: float
    mode: Mode
    max_actions: int
    time_limit_s: float


def run_settings(opts: PlanOptions, cfg: Config) -> RunSettings:
    """Fill the options not given from ``cfg.planning``; raises :class:`InputError` on a
    value no run can use (a budget or time limit of 0 or less, negative workers)."""
    pc = cfg.planning
    workers = pc.workers if opts.workers is None else opts.workers
    budget = pc.budget_s if opts.budget_s is None else opts.budget_s
    max_actions = pc.max_actions if opts.max_actions is None else opts.max_actions
    limit = pc.time_limit_s if opts.time_limit_s is None else opts.time_limit_s
    if workers < 0:
        raise InputError(f"workers {workers}: must be 0 (every core) or more")
    if not budget > 0:
        raise InputError(f"budget {budget} s: must be more than 0")
    if max_actions < 1:
        raise InputError(f"max actions {max_actions}: must be 1 or more")
    if not limit > 0:
        raise InputError(f"time limit {limit} s: must be more than 0")
    n = workers if workers > 0 else (os.cpu_count() or 1)
    return RunSettings(int(opts.seed), int(n), float(budget), Mode(opts.mode), int(max_actions), float(limit))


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
