"""``--dry-run``: a robot and a gripper that record every command and move nothing.

:class:`DryRunCell` wraps a cell: its camera and the arm's state at connect are real,
every command goes to :class:`DryRunRobot` / :class:`DryRunGripper` inside the same fence
(so a dry run shows the refusals a real run would meet).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from remp_robot.backends.cell import CellParts
from remp_robot.backends.commands import CommandResult, MoveJoints, MoveLinear, Status, VacuumCommand
from remp_robot.backends.interfaces import Gripper, Robot, RobotState, Watch
from remp_robot.backends.safety import SafeRobot
from remp_robot.model.transform import T_to_pose6


@dataclass
class DryRunRobot(Robot):
    """Records every command and returns ``OK`` without moving.

    Its state is the last commanded pose: a ``MoveLinear``'s last waypoint, or a
    ``MoveJoints``' joints through ``fk`` (when given) for the TCP.  It starts from
    ``q0`` / ``tcp_pose0`` (the real arm's state read once, or the home pose).
    """

    q0: tuple[float, ...] = (0.0,) * 6
    tcp_pose0: tuple[float, ...] = (0.0,) * 6
    fk: Callable[[np.ndarray], np.ndarray] | None = None
    commands: list = field(default_factory=list)

    def __post_init__(self):
        self._q = np.asarray(self.q0, float)
        self._tcp = np.asarray(self.tcp_pose0, float)
        self._t0 = time.monotonic()

    def state(self) -> RobotState:
        self._require()
        return RobotState(q=self._q.copy(), tcp_pose_in_base=self._tcp.copy(),
                          time_s=time.monotonic() - self._t0, mode="dry_run")

    def stop(self) -> None:
        pass

    def move_linear(self, cmd: MoveLinear, watch: Watch | None = None) -> CommandResult:
        self._require()
        self.commands.append(cmd)
        self._tcp = np.asarray(cmd.poses[-1], float)
        return CommandResult(Status.OK, 0.0, "dry run: not moved")

    def move_joints(self, cmd: MoveJoints) -> CommandResult:
        self._require()
        self.commands.append(cmd)
        self._q = np.asarray(cmd.q, float)
        if self.fk is not None:
            self._tcp = T_to_pose6(self.fk(self._q))
        return CommandResult(Status.OK, 0.0, "dry run: not moved")


@dataclass
class DryRunGripper(Gripper):
    """Records vacuum commands, never touches the valves, and reports every grip as
    confirmed (so a dry run shows a whole plan's commands)."""

    commands: list = field(default_factory=list)
    _on: bool = field(default=False, init=False, repr=False, compare=False)

    def command(self, cmd: VacuumCommand) -> CommandResult:
        self._require()
        self.commands.append(cmd)
        self._on = cmd.on
        return CommandResult(Status.OK, 0.0, "dry run: vacuum not switched")

    def vacuum_pct(self) -> dict[str, float]:
        self._require()
        return {ch: 0.0 for ch in self.channels}

    def holding(self) -> bool:
        self._require()
        return self._on


class DryRunCell(CellParts):
    """``inner``'s camera, model, table and fence; a recording robot and gripper starting
    where ``inner``'s arm stands.  ``inner`` is opened and closed with it unless it is
    connected already."""

    dry_run = True

    def __init__(self, inner):
        self.inner = inner
        self.name = f"{inner.name} (dry run)"
        self.camera, self.model, self.table, self.fence = inner.camera, inner.model, inner.table, inner.fence
        self.arm = DryRunRobot(fk=self.model.fk_tcp)
        self.robot = SafeRobot(self.arm, self.fence, fk=self.model.fk_tcp)
        self.gripper = DryRunGripper()

    def connect(self) -> "DryRunCell":
        self._opened_inner = not self.inner.robot.is_connected  # a connected cell is used as it is
        if self._opened_inner:
            self.inner.connect()
        state = self.inner.robot.state()  # start from where the real arm stands
        self.arm._q, self.arm._tcp = np.asarray(state.q, float), np.asarray(state.tcp_pose_in_base, float)
        self.robot.connect()
        self.gripper.connect()
        return self

    def disconnect(self) -> None:
        self.gripper.disconnect()
        self.robot.disconnect()
        if getattr(self, "_opened_inner", False):
            self.inner.disconnect()

    def describe(self) -> str:
        return f"{self.inner.describe()}, dry run: nothing moves"
