"""A safety envelope around any :class:`Robot`, and a dry-run robot that only records.

The fence is a box for the TCP (and optionally other points fixed to the tool, e.g. the
cup rims or the camera body) in the robot's base frame: the workspace rectangle grown by
a margin on each side, from a floor just under the table top up to a maximum height.
The box is oriented like the workspace (``T_box_in_base``), so a table that is turned in
the base frame still gets a tight box.

:class:`SafeRobot` checks every move *before* anything is sent:

* ``MoveLinear``: every waypoint, and the straight segments between them (from the
  current TCP pose to the first waypoint too), sampled every ``step_m`` of TCP travel
  and every ``step_rad`` of tool rotation.  The TCP itself moves on straight lines, so
  for the TCP alone the box's convexity already guarantees the segments; points fixed
  to the tool away from the TCP do not, once the wrist turns, which is why the sampling
  is dense.  A move that starts outside the box (the arm was jogged out by hand) is
  still checked from its first waypoint on, so it can always be brought back in.
* ``MoveJoints``: the joint-space straight line (what ``moveJ`` follows) sampled every
  ``step_rad`` of the largest joint change, through forward kinematics (the UR5e's DH
  model unless another ``fk`` is given), every tool point checked in the box.
* Speed caps: a linear speed above ``max_linear_speed_m_s`` or a joint speed above
  ``max_joint_speed_rad_s`` is **refused** (``Status.FENCE``), never clipped: what the
  session records is then exactly what was sent, and a config asking for more than the
  cell allows is found at the first move instead of silently running slower.

A refused command returns ``Status.FENCE`` with a one-line message naming the first
offending waypoint or sample, the box face it crosses and by how much; the wrapped
robot receives nothing (``SafeRobot.refused`` keeps the refused commands).

:class:`DryRunRobot` is the ``--dry-run`` robot: it records every command, returns
``OK`` without moving, and reports the last commanded pose as its state;
:class:`DryRunGripper` does the same for the vacuum.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from remp_robot.backends.commands import CommandResult, MoveJoints, MoveLinear, Status, VacuumCommand
from remp_robot.backends.interfaces import Gripper, Robot, RobotState, Watch
from remp_robot.errors import ConfigError
from remp_robot.model.transform import (T_to_pose6, invert, make_T, matrix_to_rotvec, pose6_to_T,
                                        rotvec_to_matrix, xyzyaw_to_T)

_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class FenceSettings:
    """The TCP box in its own frame ``T_box_in_base`` (4x4), from ``lo`` to ``hi`` (m).

    ``tool_points_in_tcp`` (N, 3) are the points fixed to the tool that must stay in
    the box (the TCP itself, ``(0, 0, 0)``, by default).  Speeds are caps, not targets.
    """

    T_box_in_base: tuple[tuple[float, ...], ...]
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    max_linear_speed_m_s: float = 0.5
    max_joint_speed_rad_s: float = 1.5
    tool_points_in_tcp: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)
    step_m: float = 0.005
    step_rad: float = math.radians(2.0)

    def __post_init__(self):
        T = np.asarray(self.T_box_in_base, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ConfigError("fence: T_box_in_base must be a finite 4x4 transform")
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
            raise ConfigError(f"fence: the box needs lo < hi on every axis, got lo={self.lo} hi={self.hi}")
        if not (self.max_linear_speed_m_s > 0 and self.max_joint_speed_rad_s > 0):
            raise ConfigError("fence: the speed caps must be positive")
        if not (self.step_m > 0 and self.step_rad > 0):
            raise ConfigError("fence: step_m and step_rad must be positive")
        pts = np.asarray(self.tool_points_in_tcp, float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
            raise ConfigError("fence: tool_points_in_tcp must be a non-empty list of (x, y, z)")

    @classmethod
    def from_workspace(cls, width_m: float, depth_m: float, workspace_in_base, margin_m: float = 0.10,
                       max_z_m: float = 0.80, min_z_m: float = -0.005, **kw) -> "FenceSettings":
        """The box of a ``width x depth`` table whose frame is ``workspace_in_base``
        (x, y, z, yaw; the config's ``cell.workspace_in_base``), grown by ``margin_m``
        on each side, from ``min_z_m`` (a hair under the table top: the cups press into
        a thin object's top face) up to ``max_z_m`` above the table."""
        T = xyzyaw_to_T(*workspace_in_base)
        lo = (-margin_m, -margin_m, min_z_m)
        hi = (width_m + margin_m, depth_m + margin_m, max_z_m)
        return cls(tuple(tuple(float(v) for v in row) for row in T), lo, hi, **kw)


@dataclass(frozen=True)
class Violation:
    where: str       # e.g. "waypoint 2", "segment 1 -> 2 at 40 %"
    point_in_base: np.ndarray
    axis: str
    side: str        # "low" / "high"
    by_m: float

    def message(self) -> str:
        p = np.round(self.point_in_base, 3).tolist()
        face = f"{self.axis} {'min' if self.side == 'low' else 'max'}"
        return f"{self.where} leaves the fence by {self.by_m * 1e3:.0f} mm past the box's {face} face (TCP point {p} in base)"


class Fence:
    """Point-in-box checks (vectorised over samples and tool points)."""

    def __init__(self, settings: FenceSettings):
        self.s = settings
        self.T_box_in_base = np.asarray(settings.T_box_in_base, float)
        self.T_base_in_box = invert(self.T_box_in_base)
        self.lo = np.asarray(settings.lo, float)
        self.hi = np.asarray(settings.hi, float)
        self.tool_pts = np.asarray(settings.tool_points_in_tcp, float)

    def first_violation(self, T_tcp_in_base: np.ndarray, labels: list[str]) -> Violation | None:
        """``T_tcp_in_base`` (K, 4, 4) samples; the first sample with a tool point out of the box."""
        R = T_tcp_in_base[:, :3, :3]
        t = T_tcp_in_base[:, :3, 3]
        pts_base = np.einsum("kij,nj->kni", R, self.tool_pts) + t[:, None, :]          # (K, N, 3)
        Rb, tb = self.T_base_in_box[:3, :3], self.T_base_in_box[:3, 3]
        pts_box = pts_base @ Rb.T + tb
        below = self.lo - pts_box
        above = pts_box - self.hi
        worst = np.maximum(below, above)                                                # (K, N, 3)
        bad = worst > 1e-9
        if not bad.any():
            return None
        k = int(np.argmax(bad.any(axis=(1, 2))))
        n, a = np.unravel_index(int(np.argmax(worst[k])), worst[k].shape)
        side = "low" if below[k, n, a] > above[k, n, a] else "high"
        return Violation(labels[k], pts_base[k, n], _AXES[a], side, float(worst[k, n, a]))


def _slerp_R(R0: np.ndarray, R1: np.ndarray, fr: np.ndarray) -> np.ndarray:
    rv = matrix_to_rotvec(R0.T @ R1)
    return np.stack([R0 @ rotvec_to_matrix(rv * f) for f in fr])


def sample_segment(T0: np.ndarray, T1: np.ndarray, step_m: float, step_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Poses along the straight TCP segment ``T0 -> T1`` (both ends included), as UR's
    ``moveL`` moves: position linear, orientation along the shortest rotation.
    Returns ``(fractions (K,), T (K, 4, 4))``."""
    dist = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
    ang = float(np.linalg.norm(matrix_to_rotvec(T0[:3, :3].T @ T1[:3, :3])))
    n = max(1, int(math.ceil(max(dist / step_m, ang / step_rad))))
    fr = np.linspace(0.0, 1.0, n + 1)
    Ts = np.repeat(np.eye(4)[None], n + 1, axis=0)
    Ts[:, :3, :3] = _slerp_R(T0[:3, :3], T1[:3, :3], fr)
    Ts[:, :3, 3] = T0[:3, 3] + fr[:, None] * (T1[:3, 3] - T0[:3, 3])
    return fr, Ts


def ur5e_tcp_fk(tcp_length_m: float) -> Callable[[np.ndarray], np.ndarray]:
    """TCP pose in base (4x4) from joints: the UR5e DH model plus a tool along flange z."""
    from remp_robot.backends.sim.ur5e import fk_dh  # numpy only; no simulator import

    T_tcp_in_flange = make_T(None, [0.0, 0.0, tcp_length_m])
    return lambda q: fk_dh(q) @ T_tcp_in_flange


class SafeRobot(Robot):
    """Wraps ``inner``; refuses (``Status.FENCE``, nothing sent) what leaves the fence.

    ``fk`` maps joints to the TCP pose in base for checking ``MoveJoints``; without it
    joint moves are checked for speed only (and their end pose is not known).
    Connection, state and stop pass through.
    """

    def __init__(self, inner: Robot, settings: FenceSettings, fk: Callable[[np.ndarray], np.ndarray] | None = None):
        self.inner = inner
        self.settings = settings
        self.fence = Fence(settings)
        self.fk = fk
        self.refused: list[tuple[MoveJoints | MoveLinear, str]] = []

    # connection ----------------------------------------------------------------------
    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    @property
    def is_connected(self) -> bool:
        return self.inner.is_connected

    def state(self) -> RobotState:
        return self.inner.state()

    def stop(self) -> None:
        self.inner.stop()

    # checks --------------------------------------------------------------------------
    def check_linear(self, cmd: MoveLinear, start_pose: np.ndarray | None) -> str | None:
        """The reason ``cmd`` is refused, or None.  ``start_pose``: the TCP now (6-vector)."""
        s = self.settings
        if cmd.speed_m_s > s.max_linear_speed_m_s:
            return (f"linear speed {cmd.speed_m_s:g} m/s is above the fence's cap of "
                    f"{s.max_linear_speed_m_s:g} m/s (refused, not clipped)")
        Ts = [pose6_to_T(p) for p in cmd.poses]
        v = self.fence.first_violation(np.stack(Ts), [f"waypoint {i}" for i in range(len(Ts))])
        if v is not None:
            return v.message()
        chain = list(Ts)
        names = [str(i) for i in range(len(Ts))]
        if start_pose is not None:
            T0 = pose6_to_T(start_pose)
            if self.fence.first_violation(T0[None], ["start"]) is None:  # a start outside may come back in
                chain.insert(0, T0)
                names.insert(0, "the current pose")
        for i in range(len(chain) - 1):
            fr, samples = sample_segment(chain[i], chain[i + 1], s.step_m, s.step_rad)
            labels = [f"the segment {names[i]} -> waypoint {names[i + 1]} at {f * 100:.0f} %" for f in fr]
            v = self.fence.first_violation(samples, labels)
            if v is not None:
                return v.message()
        return None

    def check_joints(self, cmd: MoveJoints, q_now: np.ndarray | None) -> str | None:
        s = self.settings
        if cmd.speed_rad_s > s.max_joint_speed_rad_s:
            return (f"joint speed {cmd.speed_rad_s:g} rad/s is above the fence's cap of "
                    f"{s.max_joint_speed_rad_s:g} rad/s (refused, not clipped)")
        if self.fk is None:
            return None
        q1 = np.asarray(cmd.q, float)
        q0 = q1 if q_now is None else np.asarray(q_now, float)
        n = max(1, int(math.ceil(float(np.abs(q1 - q0).max()) / s.step_rad)))
        fr = np.linspace(0.0, 1.0, n + 1)
        Ts = np.stack([self.fk(q0 + f * (q1 - q0)) for f in fr])
        labels = (["the joint move's end pose"] if n == 0 else
                  [f"the joint move at {f * 100:.0f} %" if f < 1 else "the joint move's end pose" for f in fr])
        v = self.fence.first_violation(Ts, labels)
        return None if v is None else v.message()

    # moves ---------------------------------------------------------------------------
    def _refuse(self, cmd, why: str) -> CommandResult:
        self.refused.append((cmd, why))
        return CommandResult(Status.FENCE, 0.0, f"refused by the safety fence: {why}; nothing was sent")

    def move_linear(self, cmd: MoveLinear, watch: Watch | None = None) -> CommandResult:
        why = self.check_linear(cmd, self.inner.state().tcp_pose_in_base)
        if why:
            return self._refuse(cmd, why)
        return self.inner.move_linear(cmd, watch)

    def move_joints(self, cmd: MoveJoints) -> CommandResult:
        why = self.check_joints(cmd, self.inner.state().q)
        if why:
            return self._refuse(cmd, why)
        return self.inner.move_joints(cmd)


@dataclass
class DryRunRobot(Robot):
    """Records every command and returns ``OK`` without moving (``--dry-run``).

    Its state is the last commanded pose: a ``MoveLinear``'s last waypoint, or a
    ``MoveJoints``' joints through ``fk`` (when given) for the TCP.  Start from
    ``q0`` / ``tcp_pose0`` (e.g. the real arm's state read once, or the home pose).
    """

    q0: tuple[float, ...] = (0.0,) * 6
    tcp_pose0: tuple[float, ...] = (0.0,) * 6
    fk: Callable[[np.ndarray], np.ndarray] | None = None
    commands: list = field(default_factory=list)

    def __post_init__(self):
        self._q = np.asarray(self.q0, float)
        self._tcp = np.asarray(self.tcp_pose0, float)
        self._t0 = time.monotonic()

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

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
    """The ``--dry-run`` gripper: records vacuum commands, never touches the valves,
    and reports every grip as confirmed (so a dry run shows a whole plan's commands)."""

    commands: list = field(default_factory=list)

    def __post_init__(self):
        self._on = False

    def connect(self) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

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
