"""The emulated arm: the sim world's UR5e driven one physics step at a time.

A :class:`Motion` is a time-parametrised joint path (``moveJ``: the joint profile of the
sim backend; ``moveL`` through waypoints: a Cartesian path of TCP poses solved by IK every
step).  :class:`EmulatedArm` advances it in a pre-step hook of the world, so the objects
(a dragged box, a carried one) feel the arm.  A stop (``stopL``/``stopJ``, a protective
stop, an e-stop, the watchdog) slows the motion down along its own path: the path's clock
runs at a rate that falls to zero at the stop's deceleration, as a UR controller
decelerates along the programmed path.

Faults found while moving are returned by :meth:`EmulatedArm.after_step` for the
controller to act on: an arm link pressed into the table or an object (the controller's
protective stop), no IK solution on the path (the program halts, as a UR program does
on a runtime error).
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pybullet as p

from remp_robot.backends.sim.trajectory import CartesianPath, joint_profile
from remp_robot.backends.sim.ur5e import JOINT_SPEED_RAD_S
from remp_robot.backends.sim.world import IK_TOLERANCE_M, IK_TOLERANCE_RAD, SimWorld
from remp_robot.model.transform import invert, make_T, matrix_to_quat_xyzw, pose6_to_T

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Waypoint:
    """One entry of a ``moveL``/``moveJ`` (path): a TCP pose (base frame) or joints."""

    kind: str              # "l" (pose) or "j" (joints)
    target: tuple[float, ...]
    v: float
    a: float
    r: float = 0.0


class Motion:
    """Joints as a function of the path's own time; ``progress(t)`` is the waypoint index."""

    def __init__(self, q_of_t: Callable[[float], "np.ndarray | str"], duration: float, v: float,
                 progress: Callable[[float], int], kind: str, n_waypoints: int):
        self.q_of_t, self.duration, self.v, self.progress = q_of_t, duration, v, progress
        self.kind, self.n_waypoints = kind, n_waypoints
        self.t = 0.0
        self.rate = 1.0
        self.decel_per_s: float | None = None   # set when stopping: rate drops by this per second

    @property
    def done(self) -> bool:
        return self.t >= self.duration or self.rate <= 0.0

    def stop(self, decel: float) -> None:
        """Slow down to a standstill at ``decel`` (m/s^2 or rad/s^2) along the path."""
        per_s = decel / max(self.v, 1e-6)
        if self.decel_per_s is None or per_s > self.decel_per_s:
            self.decel_per_s = per_s


def quat_xyzw_to_rotvec(q) -> np.ndarray:
    """A unit quaternion (x, y, z, w) as a rotation vector, angle in [0, pi]."""
    x, y, z, qw = (float(v) for v in q)
    if qw < 0.0:
        x, y, z, qw = -x, -y, -z, -qw
    s = math.sqrt(x * x + y * y + z * z)
    k = 2.0 * math.atan2(s, qw) / s if s > 1e-12 else 2.0
    return np.array([x * k, y * k, z * k])


class EmulatedArm:
    """The world's arm under controller command (joints, TCP offset, the running motion)."""

    def __init__(self, world: SimWorld, wrist_speed_rad_s: float):
        self.world = world
        self.omega = wrist_speed_rad_s
        self.tcp_offset = np.zeros(6)
        self.motion: Motion | None = None
        self.q_cmd = world.arm_q()
        self.qd_cmd = np.zeros(6)
        self._steps = 0
        self._flange = world.links["flange"]
        self._pose_key: tuple | None = None     # (joint positions and speeds, TCP offset) of the cached values
        T = world.T_workspace_in_base
        self._ws_in_base = (T[:3, 3].tolist(), matrix_to_quat_xyzw(T[:3, :3]).tolist())
        self._off_key: tuple | None = None
        self._off: tuple = ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])
        self._pose = np.zeros(6)
        self._speed = np.zeros(6)
        world.add_pre_step_hook(self._drive)

    # --- state -------------------------------------------------------------------
    def flange_T_in_base(self) -> np.ndarray:
        return self.world.T_workspace_in_base @ self.world.link_T("flange")

    def _tcp_cache(self) -> None:
        """Pose and speed of the TCP, recomputed only when the joints or the TCP offset changed
        (read every control tick; the physics steps at about half that rate, not at all at rest).
        Composed as pybullet (position, quaternion) pairs: a rotation matrix to rotation vector
        per tick through scipy was a third of the control thread's time."""
        w = self.world
        offset = tuple(self.tcp_offset.tolist())
        key = (tuple(s[:2] for s in p.getJointStates(w.robot, w.arm_joints, physicsClientId=w.client)), offset)
        if key == self._pose_key:
            return
        if self._off_key != offset:
            T_off = pose6_to_T(self.tcp_offset)
            self._off = (T_off[:3, 3].tolist(), matrix_to_quat_xyzw(T_off[:3, :3]).tolist())
            self._off_key = offset
        ls = p.getLinkState(w.robot, self._flange, computeLinkVelocity=1, computeForwardKinematics=True,
                            physicsClientId=w.client)
        pos, quat = p.multiplyTransforms(*self._ws_in_base, ls[4], ls[5])
        pos, quat = p.multiplyTransforms(pos, quat, *self._off)
        self._pose = np.concatenate([pos, quat_xyzw_to_rotvec(quat)])
        R = w.T_workspace_in_base[:3, :3]
        self._speed = np.concatenate([R @ np.asarray(ls[6]), R @ np.asarray(ls[7])])
        self._pose_key = key

    def tcp_pose(self) -> np.ndarray:
        """``actual_TCP_pose``: the flange with the TCP offset set by ``setTcp``, base frame."""
        self._tcp_cache()
        return self._pose.copy()

    def tcp_speed(self) -> np.ndarray:
        self._tcp_cache()
        return self._speed.copy()

    @property
    def moving(self) -> bool:
        return self.motion is not None

    # --- motions -------------------------------------------------------------------
    def move_joints(self, waypoints: list[Waypoint]) -> Motion:
        q0 = self.world.arm_q()
        segs = []
        for wp in waypoints:
            q1 = np.asarray(wp.target, float)
            prof, dq = joint_profile(q0, q1, min(wp.v, JOINT_SPEED_RAD_S), wp.a)
            segs.append((q0, dq, prof))
            q0 = q1
        starts = np.concatenate([[0.0], np.cumsum([s[2].duration for s in segs])])

        def seg_of(t: float) -> int:
            return int(np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segs) - 1))

        def q_of_t(t: float):
            k = seg_of(t)
            qa, dq, prof = segs[k]
            L = max(prof.length, 1e-12)
            return qa + dq * (prof.s(t - starts[k]) / L)

        self.motion = Motion(q_of_t, float(starts[-1]), max(w.v for w in waypoints), seg_of, "moveJ", len(waypoints))
        return self.motion

    def move_linear(self, waypoints: list[Waypoint]) -> Motion:
        w = self.world
        T_off = pose6_to_T(self.tcp_offset)
        T_now = self.world.T_base_in_world @ self.flange_T_in_base() @ T_off
        Ts = [T_now] + [w.T_base_in_world @ pose6_to_T(wp.target) for wp in waypoints]
        blend = any(wp.r > 0 for wp in waypoints[:-1])
        path = CartesianPath(np.array([T[:3, 3] for T in Ts]), [T[:3, :3] for T in Ts], waypoints[0].v,
                             waypoints[0].a, self.omega, blend=blend)
        T_off_inv = invert(T_off)

        def progress(t: float) -> int:
            if len(path.seg) == 0:
                return 0
            if not blend:
                return int(np.clip(np.searchsorted(path.starts, t, side="right") - 1, 0, len(waypoints) - 1))
            s = path.profiles[0].s(t)
            return int(np.clip(np.searchsorted(path.cum, s, side="right") - 1, 0, len(waypoints) - 1))

        def q_of_t(t: float):
            pos, R = path.at(t)
            return self._ik(make_T(R, pos) @ T_off_inv)

        self.motion = Motion(q_of_t, path.duration, waypoints[0].v, progress, "moveL", len(waypoints))
        return self.motion

    def stop(self, decel: float) -> None:
        if self.motion is not None:
            self.motion.stop(decel)

    def halt(self) -> None:
        """Stand still now (no ramp)."""
        self.motion = None
        self.q_cmd, self.qd_cmd = self.world.arm_q(), np.zeros(6)

    def _ik(self, T_flange_in_world: np.ndarray):
        q, err_p, err_r = self.world.ik("flange", T_flange_in_world, (self.q_cmd, self.qd_cmd))
        if err_p > IK_TOLERANCE_M or err_r > IK_TOLERANCE_RAD:
            return f"no inverse kinematics solution on the path ({err_p * 1e3:.1f} mm off)"
        return q

    # --- stepping ----------------------------------------------------------------------
    def _drive(self) -> None:
        """Before each physics step: advance the motion and set the joints (with speeds)."""
        m = self.motion
        dt = self.world.dt
        self.fault: str | None = None
        if m is not None:
            if m.decel_per_s is not None:
                m.rate = max(0.0, m.rate - m.decel_per_s * dt)
            m.t = min(m.duration, m.t + m.rate * dt)
            target = m.q_of_t(m.t)
            if isinstance(target, str):
                self.fault = target
                self.halt()
            else:
                qd = (target - self.q_cmd) / dt
                if np.abs(qd).max() > 1.5 * JOINT_SPEED_RAD_S:
                    self.fault = f"joint speed {np.abs(qd).max():.2f} rad/s needed (a singularity on the path)"
                    self.halt()
                else:
                    self.q_cmd, self.qd_cmd = target, qd
                    if m.done:
                        self.qd_cmd = np.zeros(6)
        self.world.set_arm(self.q_cmd, self.qd_cmd)

    def after_step(self) -> tuple[str, str] | None:
        """After a physics step: ``("collision", why)``, ``("program", why)`` or None; a
        finished motion is dropped here."""
        self._steps += 1
        fault = getattr(self, "fault", None)
        if fault:
            self.fault = None
            return "program", fault
        if self.motion is not None and self.motion.done:
            self.motion = None
            self.qd_cmd = np.zeros(6)
        if self.motion is not None and self._steps % 4 == 0:
            hit = self.world.arm_contact()
            if hit:
                return "collision", hit
        return None
