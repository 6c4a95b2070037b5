"""The PyBullet world of the sim cell: table, UR5e + VGC-10 + D455, and the case's objects.

The world frame is the workspace frame of the case (table surface z = 0).  Time is
simulated time, counted in steps of ``sim.time_step_s``; nothing here reads the wall
clock.  Every PyBullet call names this world's client.
"""
from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np
import pybullet as p

from remp_robot.backends.sim.appearance import apply_appearance, is_printed
from remp_robot.backends.sim.objects import SimObject, create_object, object_pose
from remp_robot.backends.sim.ur5e import ToolGeometry, urdf_text
from remp_robot.config import Config
from remp_robot.model.scene import Scene
from remp_robot.model.transform import invert, pose6_to_T, quat_xyzw_to_matrix, xyzyaw_to_T, make_T, matrix_to_quat_xyzw

log = logging.getLogger(__name__)

CONTACT_DEPTH_M = 1e-3  # penetration that counts as an arm collision (below: touching)
IK_TOLERANCE_M = 0.5e-3  # an IK solution farther than this from its target is none
IK_TOLERANCE_RAD = 0.01

TABLE_COLOR = (0.62, 0.60, 0.56, 1.0)


class SimWorld:
    """Owns one PyBullet client.  ``close()`` (or the context manager) ends it."""

    def __init__(self, scene: Scene, state: np.ndarray, cfg: Config, gui: bool = False):
        scene = apply_appearance(scene, cfg.sim.appearance)  # thin objects are thinner bodies
        self.scene = scene
        self.cfg = cfg
        self.dt = cfg.sim.time_step_s
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError("PyBullet could not start (is a display available for --gui?)")
        self.steps = 0
        self._hooks: list[Callable[[], None]] = []
        self._pre_hooks: list[Callable[[], None]] = []
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(self.dt, physicsClientId=c)
        # Four sub-steps: without them the suction constraint lets a dragged object lag
        # ~2 deg behind the cups under table friction (measured), with them < 0.1 deg.
        p.setPhysicsEngineParameter(numSolverIterations=80, numSubSteps=4, physicsClientId=c)
        self.T_workspace_in_base = xyzyaw_to_T(*cfg.cell.workspace_in_base)
        self.T_base_in_world = invert(self.T_workspace_in_base)
        self._make_table()
        self.tool = ToolGeometry(cfg.cell.tcp_length_m, cfg.gripper.cup_spacing_m, cfg.gripper.cup_radius_m)
        self.T_camera_in_flange_true = pose6_to_T(cfg.sim.camera_in_flange_true)
        self._urdf_dir = tempfile.TemporaryDirectory(prefix="remp-ur5e-")
        urdf = Path(self._urdf_dir.name) / "ur5e_vgc10.urdf"
        urdf.write_text(urdf_text(self.tool, self.T_camera_in_flange_true), encoding="utf-8")
        base_pos = self.T_base_in_world[:3, 3]
        base_orn = matrix_to_quat_xyzw(self.T_base_in_world[:3, :3])
        self.robot = p.loadURDF(str(urdf), basePosition=base_pos.tolist(), baseOrientation=base_orn.tolist(),
                                useFixedBase=True, physicsClientId=c)
        self.links = {p.getJointInfo(self.robot, j, physicsClientId=c)[12].decode(): j
                      for j in range(p.getNumJoints(self.robot, physicsClientId=c))}
        self.arm_joints = list(range(6))
        self.objects: dict[str, SimObject] = {}
        state = np.asarray(state, dtype=float)
        for i, o in enumerate(scene.objects):
            mass = o.mass if o.mass is not None else (cfg.sim.mass_push_kg if o.pushed else cfg.sim.mass_pick_place_kg)
            self.objects[o.id] = create_object(c, o, state[i], i, mass, cfg.sim.friction_table,
                                               printed=is_printed(cfg.sim.appearance))
        # The cups are soft bellows pressed onto the top face: they do not collide with
        # objects (grip is decided geometrically); the gripper body and the arm do.
        for name in ("cup_a", "cup_b", "tcp", "camera_optical"):
            for so in self.objects.values():
                for link in range(-1, p.getNumJoints(so.body, physicsClientId=c)):
                    p.setCollisionFilterPair(self.robot, so.body, self.links[name], link, 0, physicsClientId=c)
        # The arm is driven kinematically: its joint positions and velocities are set
        # before every step (see SimRobot).  PyBullet's default joint motors, which
        # would brake the joints to zero velocity within the step, are switched off,
        # so an object held by the suction feels the arm's real motion.
        p.setJointMotorControlArray(self.robot, self.arm_joints, p.VELOCITY_CONTROL, forces=[0.0] * 6,
                                    physicsClientId=c)
        self.set_arm(cfg.cell.home_q, np.zeros(6))
        self.settle(0.2)

    def _make_table(self) -> None:
        c = self.client
        ws = self.scene.workspace
        # The table top: the workspace plus room around it, including under the arm's base.
        base_xy = self.T_base_in_world[:2, 3]
        lo = np.minimum([0.0, 0.0], base_xy) - 0.25
        hi = np.maximum([ws.width, ws.depth], base_xy) + 0.25
        half = [(hi[0] - lo[0]) / 2, (hi[1] - lo[1]) / 2, 0.02]
        center = [(hi[0] + lo[0]) / 2, (hi[1] + lo[1]) / 2, -0.02]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=TABLE_COLOR, physicsClientId=c)
        self.table = p.createMultiBody(0, col, vis, center, physicsClientId=c)
        p.changeDynamics(self.table, -1, lateralFriction=1.0, physicsClientId=c)

    # --- time -------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.steps * self.dt

    def add_step_hook(self, fn: Callable[[], None]) -> None:
        """``fn`` runs after every physics step (e.g. the vacuum's seal and slip model)."""
        self._hooks.append(fn)

    def add_pre_step_hook(self, fn: Callable[[], None]) -> None:
        """``fn`` runs before every physics step (e.g. moving the suction's target)."""
        self._pre_hooks.append(fn)

    def arm_contact(self, depth_m: float = CONTACT_DEPTH_M) -> str | None:
        """``"<link> hit <body>"`` for the first arm link (not the tool) touching anything deeper
        than ``depth_m``, else None: what the cell treats as a protective stop."""
        skip = {-1, 0, self.links["cup_a"], self.links["cup_b"], self.links["tcp"], self.links["camera_optical"]}
        for cp in p.getContactPoints(bodyA=self.robot, physicsClientId=self.client):
            if cp[3] in skip or cp[8] > -depth_m:
                continue
            other = "the table" if cp[2] == self.table else next(
                (oid for oid, so in self.objects.items() if so.body == cp[2]), f"body {cp[2]}")
            link = p.getJointInfo(self.robot, cp[3], physicsClientId=self.client)[12].decode()
            return f"{link} hit {other}"
        return None

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            for fn in self._pre_hooks:
                fn()
            p.stepSimulation(physicsClientId=self.client)
            self.steps += 1
            for fn in self._hooks:
                fn()

    def settle(self, seconds: float) -> None:
        self.step(max(1, int(round(seconds / self.dt))))

    # --- queries ------------------------------------------------------------------
    def link_T(self, name: str) -> np.ndarray:
        """World pose (4x4) of a robot link frame."""
        ls = p.getLinkState(self.robot, self.links[name], computeForwardKinematics=True, physicsClientId=self.client)
        return make_T(quat_xyzw_to_matrix(ls[5]), ls[4])

    def arm_q(self) -> np.ndarray:
        """The arm's joint positions (rad)."""
        return np.array([p.getJointState(self.robot, j, physicsClientId=self.client)[0] for j in self.arm_joints])

    def set_arm(self, q, qd) -> None:
        """Joint positions and speeds set at once (kinematically)."""
        for j, qj, vj in zip(self.arm_joints, q, qd):
            p.resetJointState(self.robot, j, float(qj), float(vj), physicsClientId=self.client)

    def ik(self, link: str, T_in_world: np.ndarray, restore: tuple[np.ndarray, np.ndarray]
           ) -> tuple[np.ndarray, float, float]:
        """Joints putting ``link`` at ``T_in_world`` (PyBullet's IK from the joints as they are,
        up to three rounds) and the solution's residual (m, rad); the joints are then set back to
        ``restore`` (positions, speeds)."""
        pos, orn = T_in_world[:3, 3].tolist(), matrix_to_quat_xyzw(T_in_world[:3, :3]).tolist()
        for _ in range(3):
            q = np.array(p.calculateInverseKinematics(self.robot, self.links[link], pos, orn, maxNumIterations=100,
                                                      residualThreshold=1e-7, physicsClientId=self.client))[:6]
            self.set_arm(q, np.zeros(6))
            T = self.link_T(link)
            err_p = float(np.linalg.norm(T[:3, 3] - T_in_world[:3, 3]))
            err_r = float(np.arccos(np.clip((np.trace(T[:3, :3].T @ T_in_world[:3, :3]) - 1) / 2, -1, 1)))
            if err_p < IK_TOLERANCE_M / 5 and err_r < IK_TOLERANCE_RAD / 5:
                break
        self.set_arm(*restore)
        return q, err_p, err_r

    def object_poses(self) -> dict[str, np.ndarray]:
        """SE(2) poses of every object in the workspace frame."""
        return {oid: object_pose(self.client, so.body) for oid, so in self.objects.items()}

    def state(self) -> np.ndarray:
        """``(n, 3)`` poses in the scene's object order."""
        poses = self.object_poses()
        return np.array([poses[o.id] for o in self.scene.objects])

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None
        self._urdf_dir.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
