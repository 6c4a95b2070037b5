"""The REMP case: a rectangular workspace and objects with start and goal poses."""
from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np


class Primitive(str, enum.Enum):
    """How an object may be moved (``remp-scene/1`` ``primitive``)."""

    PICK_PLACE = "pick_place"
    PUSH = "push"

    @classmethod
    def parse(cls, value: str) -> "Primitive":
        try:
            return cls(value)
        except ValueError:
            valid = ", ".join(repr(p.value) for p in cls)
            raise ValueError(f"unknown primitive {value!r} (valid: {valid})") from None


@dataclass(frozen=True)
class Workspace:
    """The usable table area: x in [0, width], y in [0, depth] (metres), z = 0 the surface."""

    width: float
    depth: float


@dataclass(frozen=True, eq=False)
class ObjectSpec:
    """One object: a prism of ``height`` over ``polygon`` (object frame, CCW, metres)."""

    id: str
    polygon: np.ndarray  # (V, 2) float, counter-clockwise
    height: float
    primitive: Primitive
    start: np.ndarray  # (3,) x, y, theta
    goal: np.ndarray  # (3,)
    color: str | None = None
    mass: float | None = None
    label: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def radius(self) -> float:
        """Distance from the object frame's origin to its farthest vertex (m)."""
        return float(np.hypot(self.polygon[:, 0], self.polygon[:, 1]).max())

    @property
    def pushed(self) -> bool:
        return self.primitive is Primitive.PUSH


@dataclass(frozen=True, eq=False)
class Scene:
    """A rearrangement case (``remp-scene/1``)."""

    name: str
    workspace: Workspace
    objects: tuple[ObjectSpec, ...]
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.objects)

    @property
    def ids(self) -> list[str]:
        return [o.id for o in self.objects]

    def index(self, object_id: str) -> int:
        for i, o in enumerate(self.objects):
            if o.id == object_id:
                return i
        raise KeyError(object_id)

    @property
    def start_state(self) -> np.ndarray:
        """``(n, 3)`` start poses, in object order."""
        return np.array([o.start for o in self.objects], dtype=float)

    @property
    def goal_state(self) -> np.ndarray:
        """``(n, 3)`` goal poses, in object order."""
        return np.array([o.goal for o in self.objects], dtype=float)

    @property
    def pushed_mask(self) -> np.ndarray:
        return np.array([o.pushed for o in self.objects], dtype=bool)

    def with_start(self, state: np.ndarray) -> "Scene":
        """The same case starting from ``state`` (e.g. the state after some actions)."""
        state = np.asarray(state, dtype=float)
        return replace(self, objects=tuple(replace(o, start=state[i].copy()) for i, o in enumerate(self.objects)))
