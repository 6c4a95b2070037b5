"""Plans: ordered actions on objects (``remp-plan/1``)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from remp_robot.model.scene import Primitive


@dataclass(frozen=True, eq=False)
class Action:
    """Move one object.  ``path[0]`` is its pose before, ``path[-1]`` after.

    A pick-n-place has exactly two poses; a push has two or more waypoints joined by
    straight SE(2) segments.  ``cost`` is the planner's unitless action cost.
    """

    object_id: str
    primitive: Primitive
    path: np.ndarray  # (k, 3)
    cost: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)  # unknown keys of a read action, kept

    @property
    def start(self) -> np.ndarray:
        return self.path[0]

    @property
    def end(self) -> np.ndarray:
        return self.path[-1]


@dataclass(eq=False)
class Plan:
    """A planner's answer for one scene."""

    scene: str
    planner: str
    solved: bool
    actions: list[Action]
    plan_time_s: float = 0.0
    robot_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

