"""The safety fence around every cell's arm: a box for the TCP, checked before anything moves.

The box is the table (``cell.workspace_size_m`` in ``cell.workspace_in_base``) grown by
``cell.fence_margin_m`` on each side, from ``fence.min_z_m`` (a hair under the table top:
the cups press into a thin object's top face) up to ``cell.fence_max_z_m`` above it, in the
table's frame, so a table turned in the base frame still gets a tight box.  Optionally
other points fixed to the tool (cup rims, the camera body) must stay in it too.

:class:`SafeRobot` wraps any :class:`Robot` and checks every move *before* it is sent:

* ``MoveLinear``: every waypoint, and the straight segments between them (from the
  current TCP pose to the first waypoint too), sampled every ``STEP_M`` of TCP travel
  and every ``STEP_RAD`` of tool rotation (points away from the TCP sweep outside a box
  their ends are in once the wrist turns).  A move that starts outside the box (the arm
  was jogged out by hand) is checked from its first waypoint on, so it can come back.
* ``MoveJoints``: the joint-space straight line (what ``moveJ`` follows) sampled every
  ``STEP_RAD`` of the largest joint change, through the robot model's forward kinematics.
* Speed caps (``fence.max_linear_speed_m_s``, ``fence.max_joint_speed_rad_s``): a faster
  command is **refused**, never clipped, so a session records exactly what was sent.

A refused command returns ``Status.FENCE`` with one line naming the fence, the first
offending waypoint or sample, the box face it crosses and by how much; the wrapped robot
receives nothing (``SafeRobot.refused`` keeps the refused commands).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from remp_robot.backends.commands import CommandResult, MoveJoints, MoveLinear, Status
from remp_robot.backends.interfaces import Robot, RobotState, Watch
from remp_robot.config import Config, FenceConfig
from remp_robot.errors import ConfigError
from remp_robot.model.transform import invert, matrix_to_rotvec, pose6_to_T, rotvec_to_matrix, xyzyaw_to_T

STEP_M = 0.005
STEP_RAD = math.radians(2.0)
_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Violation:
    where: str       # e.g. "waypoint 2", "the segment 1 -> waypoint 2 at 40 %"
    point_in_base: np.ndarray
    axis: str
    side: str        # "low" / "high"
    by_m: float

    def message(self) -> str:
        p = np.round(self.point_in_base, 3).tolist()
        face = f"{self.axis} {'min' if self.side == 'low' else 'max'}"
        return f"{self.where} leaves the fence by {self.by_m * 1e3:.0f} mm past the box's {face} face (TCP point {p} in base)"


class Fence:
    """The TCP box from ``lo`` to ``hi`` (m) in its frame ``T_box_in_base`` (4x4), the
    speed caps of ``limits`` and the tool points (N, 3) that must stay inside."""

    def __init__(self, T_box_in_base, lo, hi, limits: FenceConfig = FenceConfig(),
                 tool_points_in_tcp=((0.0, 0.0, 0.0),)):
        self.T_box_in_base = np.asarray(T_box_in_base, float)
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.limits = limits
        self.tool_pts = np.asarray(tool_points_in_tcp, float)
        if self.T_box_in_base.shape != (4, 4) or not np.all(np.isfinite(self.T_box_in_base)):
            raise ConfigError("fence: T_box_in_base must be a finite 4x4 transform")
        if self.lo.shape != (3,) or self.hi.shape != (3,) or not np.all(self.hi > self.lo):
            raise ConfigError(f"fence: the box needs lo < hi on every axis, got lo={list(lo)} hi={list(hi)}")
        if self.tool_pts.ndim != 2 or self.tool_pts.shape[1] != 3 or len(self.tool_pts) == 0:
            raise ConfigError("fence: tool_points_in_tcp must be a non-empty list of (x, y, z)")
        self.T_base_in_box = invert(self.T_box_in_base)

    @classmethod
    def around_table(cls, cfg: Config) -> "Fence":
        """The cell's fence: the table of ``cell.workspace_size_m`` at ``cell.workspace_in_base``,
        grown by ``cell.fence_margin_m``, from ``fence.min_z_m`` to ``cell.fence_max_z_m``."""
        c = cfg.cell
        (w, d), m = c.workspace_size_m, c.fence_margin_m
        return cls(xyzyaw_to_T(*c.workspace_in_base), (-m, -m, cfg.fence.min_z_m), (w + m, d + m, c.fence_max_z_m),
                   cfg.fence)

    def describe(self) -> str:
        return (f"TCP fence (workspace frame) {np.round(self.lo, 3).tolist()} .. {np.round(self.hi, 3).tolist()} m, "
                f"caps {self.limits.max_linear_speed_m_s:g} m/s, {self.limits.max_joint_speed_rad_s:g} rad/s")

    def first_violation(self, T_tcp_in_base: np.ndarray, labels: list[str]) -> Violation | None:
        """``T_tcp_in_base`` (K, 4, 4) samples; the first sample with a tool point out of the box."""
        R, t = T_tcp_in_base[:, :3, :3], T_tcp_in_base[:, :3, 3]
        pts_base = np.einsum("kij,nj->kni", R, self.tool_pts) + t[:, None, :]          # (K, N, 3)
        pts_box = pts_base @ self.T_base_in_box[:3, :3].T + self.T_base_in_box[:3, 3]
        below, above = self.lo - pts_box, pts_box - self.hi
        worst = np.maximum(below, above)                                                # (K, N, 3)
        bad = worst > 1e-9
        if not bad.any():
            return None
        k = int(np.argmax(bad.any(axis=(1, 2))))
        n, a = np.unravel_index(int(np.argmax(worst[k])), worst[k].shape)
        side = "low" if below[k, n, a] > above[k, n, a] else "high"
        return Violation(labels[k], pts_base[k, n], _AXES[a], side, float(worst[k, n, a]))


def sample_segment(T0: np.ndarray, T1: np.ndarray, step_m: float = STEP_M,
                   step_rad: float = STEP_RAD) -> tuple[np.ndarray, np.ndarray]:
    """Poses along the straight TCP segment ``T0 -> T1`` (both ends included), as UR's
    ``moveL`` moves: position linear, orientation along the shortest rotation.
    Returns ``(fractions (K,), T (K, 4, 4))``."""
    rv = matrix_to_rotvec(T0[:3, :3].T @ T1[:3, :3])
    dist = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
    n = max(1, int(math.ceil(max(dist / step_m, float(np.linalg.norm(rv)) / step_rad))))
    fr = np.linspace(0.0, 1.0, n + 1)
    Ts = np.repeat(np.eye(4)[None], n + 1, axis=0)
    Ts[:, :3, :3] = np.stack([T0[:3, :3] @ rotvec_to_matrix(rv * f) for f in fr])
    Ts[:, :3, 3] = T0[:3, 3] + fr[:, None] * (T1[:3, 3] - T0[:3, 3])
    return fr, Ts


class SafeRobot(Robot):
    """Wraps ``inner``; refuses (``Status.FENCE``, nothing sent) what leaves the fence.

    ``fk`` maps joints to the TCP pose in base (the robot model's ``fk_tcp``) for checking
    ``MoveJoints``; without it joint moves are checked for speed only.  Connection,
    state and stop pass through.
    """

    def __init__(self, inner: Robot, fence: Fence, fk: Callable[[np.ndarray], np.ndarray] | None = None):
        self.inner = inner
        self.fence = fence
        self.fk = fk
        self.refused: list[tuple[MoveJoints | MoveLinear, str]] = []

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

    def check_linear(self, cmd: MoveLinear, start_pose: np.ndarray | None) -> str | None:
        """The reason ``cmd`` is refused, or None.  ``start_pose``: the TCP now (6-vector)."""
        cap = self.fence.limits.max_linear_speed_m_s
        if cmd.speed_m_s > cap:
            return f"linear speed {cmd.speed_m_s:g} m/s is above the fence's cap of {cap:g} m/s (refused, not clipped)"
        chain = [pose6_to_T(p) for p in cmd.poses]
        names = [str(i) for i in range(len(chain))]
        v = self.fence.first_violation(np.stack(chain), [f"waypoint {i}" for i in names])
        if v is not None:
            return v.message()
        if start_pose is not None:
            T0 = pose6_to_T(start_pose)
            if self.fence.first_violation(T0[None], ["start"]) is None:  # a start outside may come back in
                chain.insert(0, T0)
                names.insert(0, "the current pose")
        for i in range(len(chain) - 1):
            fr, samples = sample_segment(chain[i], chain[i + 1])
            labels = [f"the segment {names[i]} -> waypoint {names[i + 1]} at {f * 100:.0f} %" for f in fr]
            v = self.fence.first_violation(samples, labels)
            if v is not None:
                return v.message()
        return None

    def check_joints(self, cmd: MoveJoints, q_now: np.ndarray | None) -> str | None:
        cap = self.fence.limits.max_joint_speed_rad_s
        if cmd.speed_rad_s > cap:
            return (f"joint speed {cmd.speed_rad_s:g} rad/s is above the fence's cap of {cap:g} rad/s "
                    "(refused, not clipped)")
        if self.fk is None:
            return None
        q1 = np.asarray(cmd.q, float)
        q0 = q1 if q_now is None else np.asarray(q_now, float)
        n = max(1, int(math.ceil(float(np.abs(q1 - q0).max()) / STEP_RAD)))
        fr = np.linspace(0.0, 1.0, n + 1)
        Ts = np.stack([self.fk(q0 + f * (q1 - q0)) for f in fr])
        labels = [f"the joint move at {f * 100:.0f} %" if f < 1 else "the joint move's end pose" for f in fr]
        v = self.fence.first_violation(Ts, labels)
        return None if v is None else v.message()

    def _refuse(self, cmd, why: str) -> CommandResult:
        self.refused.append((cmd, why))
        return CommandResult(Status.FENCE, 0.0, f"refused by the safety fence: {why}; nothing was sent")

    def move_linear(self, cmd: MoveLinear, watch: Watch | None = None) -> CommandResult:
        why = self.check_linear(cmd, self.inner.state().tcp_pose_in_base)
        return self._refuse(cmd, why) if why else self.inner.move_linear(cmd, watch)

    def move_joints(self, cmd: MoveJoints) -> CommandResult:
        why = self.check_joints(cmd, self.inner.state().q)
        return self._refuse(cmd, why) if why else self.inner.move_joints(cmd)
