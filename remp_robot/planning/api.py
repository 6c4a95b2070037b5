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
from remp_robot.model.plan import Plan
from remp_robot.model.scene import Scene


class Mode(str, enum.Enum):
    """Receding horizon (decide one action, apply, re-plan) or plan the whole sequence once."""

    RECEDING = "receding"
    ONCE = "once"


@dataclass(frozen=True)
class PlanOptions:
    seed: int = 0
    workers: int = 0  # 0 = every core
    budget_s: float | None = None  # per decision; None = the planner's config value
    mode: Mode = Mode.RECEDING
    max_actions: int | None = None  # None = the planner's config value
    time_limit_s: float | None = None  # hard bound for the whole plan (benchmarks)

    @property
    def n_workers(self) -> int:
        return self.workers if self.workers > 0 else (os.cpu_count() or 1)


PlannerFn = Callable[[Scene, Config, PlanOptions], Plan]
PLANNERS: dict[str, PlannerFn] = {}


def register(name: str):
    def deco(fn: PlannerFn) -> PlannerFn:
        PLANNERS[name] = fn
        return fn

    return deco


def _load_builtin() -> None:
    from remp_robot.planning import hbfs  # noqa: F401

    try:
        from remp_robot.planning import pmmr  # noqa: F401
    except ImportError:  # not written yet
        pass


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
