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
import pybullet as p

from remp_robot.backends.commands import CommandResult, MoveJoints, MoveLinear, Status
from remp_robot.backends.interfaces import Robot, RobotState, Watch
from remp_robot.backends.sim.trajectory import CartesianPath, joint_profile
from remp_robot.model.robot import UR5E
from remp_robot.backends.sim.world import SimWorld
from remp_robot.model.transform import T_to_pose6, make_T, matrix_to_quat_xyzw, pose6_to_T

log = logging.getLogger(__name__)

IK_TOLERANCE_M = 0.5e-3
IK_TOLERANCE_RAD = 0.01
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
        self._q_cmd = self._q()
        self._qd_cmd = np.zeros(6)
        self.world.add_pre_step_hook(self._drive)
        self._connected = True

    def _drive(self) -> None:
        """Before each physics step: joints at the commanded positions and velocities
        (the arm stands still between motions, as a braked UR does)."""
        self._set_joints(self._q_cmd, self._qd_cmd)

    # --- state ----------------------------------------------------------------------
    def _q(self) -> np.ndarray:
        w = self.world
        return np.array([p.getJointState(w.robot, j, physicsClientId=w.client)[0] for j in w.arm_joints])

    def tcp_T_in_base(self) -> np.ndarray:
        w = self.world
        return w.T_workspace_in_base @ w.link_T("tcp")

    def flange_T_in_base(self) -> np.ndarray:
        w = self.world
        return w.T_workspace_in_base @ w.link_T("flange")

    def state(self) -> RobotState:
        self._require()
        return RobotState(q=self._q(), tcp_pose_in_base=T_to_pose6(self.tcp_T_in_base()), time_s=self.world.time_s)

    def stop(self) -> None:
        self._stop = True

    # --- motion -----------------------------------------------------------------------
    def _set_joints(self, q: np.ndarray, qd: np.ndarray) -> None:
        w = self.world
        for j, qj, vj in zip(w.arm_joints, q, qd):
            p.resetJointState(w.robot, j, float(qj), float(vj), physicsClientId=w.client)

    def _ik(self, T_tcp_in_world: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Joints reaching a TCP pose, and the residual (m, rad) of the solution."""
        w = self.world
        c = w.client
        q_seed = self._q()
        pos = T_tcp_in_world[:3, 3].tolist()
        orn = matrix_to_quat_xyzw(T_tcp_in_world[:3, :3]).tolist()
        q = q_seed
        err_p = err_r = np.inf
        for _ in range(3):
            q = np.array(p.calculateInverseKinematics(w.robot, w.links["tcp"], pos, orn, maxNumIterations=100,
                                                      residualThreshold=1e-7, physicsClientId=c))[:6]
            self._set_joints(q, np.zeros(6))
            T = w.link_T("tcp")
            err_p = float(np.linalg.norm(T[:3, 3] - T_tcp_in_world[:3, 3]))
            Rerr = T[:3, :3].T @ T_tcp_in_world[:3, :3]
            err_r = float(np.arccos(np.clip((np.trace(Rerr) - 1) / 2, -1, 1)))
            if err_p < IK_TOLERANCE_M / 5 and err_r < IK_TOLERANCE_RAD / 5:
                break
        self._set_joints(q_seed, self._qd_cmd)
        return q, err_p, err_r

    def _run(self, q_of_t, duration: float, watch: Watch | None) -> CommandResult:
        """Drive the arm along ``q_of_t(t)`` (joints or None = unreachable) for ``duration``."""
        w = self.world
        t0 = w.time_s
        self._stop = False
        n = max(1, int(np.ceil(duration / w.dt)))
        q_prev = self._q()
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
        self._set_joints(self._q_cmd, self._qd_cmd)

    def move_joints(self, cmd: MoveJoints) -> CommandResult:
        self._require()
        q0 = self._q()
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
            q, ep, er = self._ik(make_T(R, pos))
            if ep > IK_TOLERANCE_M or er > IK_TOLERANCE_RAD:
                return f"no joint solution within {IK_TOLERANCE_M * 1e3:.1f} mm at {T_to_pose6(w.T_workspace_in_base @ make_T(R, pos))[:3].round(3).tolist()} (base frame)"
            return q

        return self._run(q_of_t, path.duration, watch)
