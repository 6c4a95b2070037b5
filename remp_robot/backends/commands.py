"""Commands sent to a robot or gripper backend, and what came back.

The same frozen values go to the sim and to the UR backend, and are what a session
records: ``to_dict`` gives their JSON form.  Poses are UR-style 6-vectors
``[x, y, z, rx, ry, rz]`` of the TCP in the robot's base frame (m, rad).
"""
from __future__ import annotations

import enum
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from remp_robot.model.jsonable import jsonable


class _Record:
    def to_dict(self) -> dict:
        """The JSON form (what a session records)."""
        return jsonable(asdict(self))


class Status(str, enum.Enum):
    """How a command ended."""

    OK = "ok"
    GRIP_LOST = "grip_lost"          # vacuum dropped while holding an object
    NO_GRIP = "no_grip"              # vacuum never reached the confirmation level
    UNREACHABLE = "unreachable"      # no joint solution / outside the arm's reach
    FENCE = "fence"                  # a pose outside the safety envelope: refused, nothing moved
    PROTECTIVE_STOP = "protective_stop"
    EMERGENCY_STOP = "emergency_stop"
    CONNECTION_LOST = "connection_lost"
    TIMEOUT = "timeout"
    STOPPED = "stopped"              # stopped on request (Ctrl-C, an abort condition)
    COLLISION = "collision"

    @property
    def ok(self) -> bool:
        return self is Status.OK


@dataclass(frozen=True)
class MoveJoints(_Record):
    """``moveJ``: joint-space move to ``q`` (rad) at ``speed_rad_s`` / ``accel_rad_s2``."""

    q: tuple[float, ...]
    speed_rad_s: float = 1.0
    accel_rad_s2: float = 1.4
    kind: str = "move_joints"


@dataclass(frozen=True)
class MoveLinear(_Record):
    """``moveL`` through one or more TCP waypoints (straight Cartesian segments).

    ``blend_m`` rounds the corners between waypoints (0: stop at each); the whole path
    follows one speed profile, as UR's ``moveL`` with a path of blended poses does.
    A move that carries or drags a gripped object is sent with the gripper's grip watch
    (``Robot.execute(cmd, watch)``): the backend stops it as soon as the grip is lost.
    """

    poses: tuple[tuple[float, ...], ...]
    speed_m_s: float = 0.25
    accel_m_s2: float = 1.2
    blend_m: float = 0.0
    kind: str = "move_linear"

    def __post_init__(self):
        if not self.poses:
            raise ValueError("MoveLinear needs at least one pose")
        for p in self.poses:
            if len(p) != 6 or not all(np.isfinite(p)):
                raise ValueError(f"a TCP pose is 6 finite numbers, got {p!r}")


@dataclass(frozen=True)
class VacuumCommand(_Record):
    """Grip (``on``) or release on the gripper's channels, at ``vacuum_pct`` (0-80 %)."""

    on: bool
    channels: tuple[str, ...] = ("A", "B")
    vacuum_pct: float = 60.0
    kind: str = "vacuum"


Command = MoveJoints | MoveLinear | VacuumCommand


@dataclass(frozen=True)
class CommandResult(_Record):
    """What a backend did with a command: status, its duration on the robot's clock,
    a message for the user and backend details (e.g. the measured vacuum)."""

    status: Status
    duration_s: float = 0.0
    message: str = ""
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status.ok
