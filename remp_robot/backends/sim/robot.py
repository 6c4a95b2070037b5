"""The simulated UR5e: ``moveJ`` / ``moveL`` executed step by step in simulated time.

The arm is position-controlled like the real one, which tracks its commanded path to a
fraction of a millimetre: every step the joint targets from IK (PyBullet's, seeded with
the current joints) are set kinematically, with their velocities, so the physics of the
objects (a dragged book, a carried box) sees the arm move.  A step whose IK misses the
target, or an arm link that hits the table or an object, stops the motion as the real
controller's protective stop would.
"""
from __future__ import annotations

import logging

import numpy as np

from remp_robot.backends.commands import CommandResult, MoveJoints, MoveLinear, Status
from remp_robot.backends.interfaces import Robot, RobotState, Watch
from remp_robot.backends.sim.trajectory import CartesianPath, joint_profile
from remp_robot.model.robot import UR5E
from remp_robot.backends.sim.world import IK_TOLERANCE_M, IK_TOLERANCE_RAD, SimWorld
from remp_robot.model.transform import T_to_pose6, make_T, pose6_to_T

log = logging.getLogger(__name__)

_SETTLE_STEPS = 6


class SimRobot(Robot):
    """A :class:`Robot` over a :class:`SimWorld` (shared with the sim gripper and camera)."""

    def __init__(self, world_factory, max_tool_rotation_rad_s: float = 1.0):
        self._world_factory = world_factory
        self.world: SimWorld | None = None
        self.omega = max_tool_rotation_rad_s
        self._stop = False

    def connect(self) -> None:
        self.world = self._world_factory()
        self._q_cmd = self.world.arm_q()
        self._qd_cmd = np.zeros(6)
        self.world.add_pre_step_hook(self._drive)
        self._connected = True

    def _drive(self) -> None:
        """Before each physics step: joints at the commanded positions and velocities
        (the arm stands still between motions, as a braked UR does)."""
        self.world.set_arm(self._q_cmd, self._qd_cmd)

    # --- state ----------------------------------------------------------------------
    def state(self) -> RobotState:
        self._require()
        w = self.world
        return RobotState(q=w.arm_q(), tcp_pose_in_base=T_to_pose6(w.T_workspace_in_base @ w.link_T("tcp")),
                          time_s=w.time_s)

    def stop(self) -> None:
        self._stop = True

    # --- motion -----------------------------------------------------------------------
    def _run(self, q_of_t, duration: float, watch: Watch | None) -> CommandResult:
        """Drive the arm along ``q_of_t(t)`` (joints or None = unreachable) for ``duration``."""
        w = self.world
        t0 = w.time_s
        self._stop = False
        n = max(1, int(np.ceil(duration / w.dt)))
        q_prev = w.arm_q()
        for k in range(1, n + _SETTLE_STEPS + 1):
            t = min(k * w.dt, duration)
            target = q_of_t(t)
            if isinstance(target, str):
                return CommandResult(Status.UNREACHABLE, w.time_s - t0, target)
            qd = (target - q_prev) / w.dt
            if np.abs(qd).max() > 1.5 * UR5E.joint_speed_rad_s:
                return CommandResult(Status.UNREACHABLE, w.time_s - t0,
                                     f"joint speed {np.abs(qd).max():.2f} rad/s needed (a singularity on the path)")
            self._q_cmd, self._qd_cmd = target, (qd if k <= n else np.zeros(6))
            q_prev = target
            w.step()
            if k % 4 == 0:
                hit = self.world.arm_contact()
                if hit:
                    self._hold(q_prev)
                    return CommandResult(Status.COLLISION, w.time_s - t0, f"protective stop: {hit}")
            if watch is not None:
                status = watch()
                if status is not None:
                    self._hold(q_prev)
                    return CommandResult(status, w.time_s - t0, f"motion stopped: {status.value}")
            if self._stop:
                self._hold(q_prev)
                return CommandResult(Status.STOPPED, w.time_s - t0, "stopped on request")
        self._hold(q_prev)
        return CommandResult(Status.OK, w.time_s - t0)

    def _hold(self, q: np.ndarray) -> None:
        self._q_cmd, self._qd_cmd = np.asarray(q, dtype=float), np.zeros(6)
        self.world.set_arm(self._q_cmd, self._qd_cmd)

    def move_joints(self, cmd: MoveJoints) -> CommandResult:
        self._require()
        q0 = self.world.arm_q()
        q1 = np.asarray(cmd.q, dtype=float)
        prof, dq = joint_profile(q0, q1, min(cmd.speed_rad_s, UR5E.joint_speed_rad_s), cmd.accel_rad_s2)
        L = max(prof.length, 1e-12)
        return self._run(lambda t: q0 + dq * (prof.s(t) / L), prof.duration, None)

    def move_linear(self, cmd: MoveLinear, watch: Watch | None = None) -> CommandResult:
        self._require()
        w = self.world
        T_now = w.link_T("tcp")
        Ts = [T_now] + [w.T_base_in_world @ pose6_to_T(pz) for pz in cmd.poses]
        path = CartesianPath(np.array([T[:3, 3] for T in Ts]), [T[:3, :3] for T in Ts],
                             cmd.speed_m_s, cmd.accel_m_s2, self.omega, blend=cmd.blend_m > 0)

        def q_of_t(t: float):
            pos, R = path.at(t)
            q, ep, er = w.ik("tcp", make_T(R, pos), (w.arm_q(), self._qd_cmd))
            if ep > IK_TOLERANCE_M or er > IK_TOLERANCE_RAD:
                return f"no joint solution within {IK_TOLERANCE_M * 1e3:.1f} mm at {T_to_pose6(w.T_workspace_in_base @ make_T(R, pos))[:3].round(3).tolist()} (base frame)"
            return q

        return self._run(q_of_t, path.duration, watch)
