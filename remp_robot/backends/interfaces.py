"""The small interfaces every backend implements: a robot arm, a vacuum gripper, a camera.

Nothing above this layer (the executor, the loop) knows which backend it drives.  A
backend does no I/O in ``__init__``; ``connect`` opens it and raises
:class:`BackendError` with a clear message when it cannot; using an unconnected backend
raises :class:`NotConnectedError`.  Backends are context managers.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Callable

import numpy as np

from remp_robot.backends.commands import CommandResult, MoveJoints, MoveLinear, Status, VacuumCommand
from remp_robot.model.frame import Frame


class BackendError(RuntimeError):
    """A backend could not do what was asked (connection refused, no camera, ...)."""


class NotConnectedError(BackendError):
    pass


@dataclass(frozen=True)
class RobotState:
    """One reading of the arm: joints (rad), TCP pose in base (UR 6-vector), mode, clock."""

    q: np.ndarray
    tcp_pose_in_base: np.ndarray
    time_s: float
    mode: str = "running"  # e.g. running, idle, protective_stop, emergency_stop, disconnected
    moving: bool = False


Watch = Callable[[], "Status | None"]


class _Connectable(abc.ABC):
    """The connected flag :meth:`_require` checks; a driver's ``connect`` opens its link before setting it."""

    _connected: bool = False

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _require(self) -> None:
        if not self._connected:
            raise NotConnectedError(f"{type(self).__name__} is not connected (call connect() first)")

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()


class Robot(_Connectable):
    """An arm taking joint and Cartesian moves (UR semantics)."""

    @abc.abstractmethod
    def state(self) -> RobotState: ...

    @abc.abstractmethod
    def move_joints(self, cmd: MoveJoints) -> CommandResult: ...

    @abc.abstractmethod
    def move_linear(self, cmd: MoveLinear, watch: Watch | None = None) -> CommandResult:
        """Run the move to its end or until something stops it; the status says what.

        ``watch`` is polled during the motion (every control cycle in sim, every few
        milliseconds on the cell); a status it returns (e.g. ``GRIP_LOST`` from the
        gripper) stops the arm at once and ends the move with that status."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Decelerate to a standstill now."""

    def execute(self, cmd: MoveJoints | MoveLinear, watch: Watch | None = None) -> CommandResult:
        if isinstance(cmd, MoveJoints):
            return self.move_joints(cmd)
        return self.move_linear(cmd, watch)


class Gripper(_Connectable):
    """A vacuum gripper with named channels (VGC-10: ``A`` and ``B``)."""

    channels: tuple[str, ...] = ("A", "B")

    @abc.abstractmethod
    def command(self, cmd: VacuumCommand) -> CommandResult:
        """Grip or release; a grip returns ``OK`` only once the measured vacuum confirms it."""

    @abc.abstractmethod
    def vacuum_pct(self) -> dict[str, float]:
        """Measured vacuum per channel (% of full vacuum)."""

    @abc.abstractmethod
    def holding(self) -> bool:
        """Whether the vacuum on every gripping channel is above the confirmation level."""

    def grip_watch(self) -> Status | None:
        """A :data:`Watch` for moves that hold an object: ``GRIP_LOST`` once the vacuum drops."""
        return None if self.holding() else Status.GRIP_LOST


class Camera(_Connectable):
    @abc.abstractmethod
    def capture(self) -> Frame:
        """One grab (colour, aligned depth, intrinsics, one timestamp); the pose is left to the caller."""
