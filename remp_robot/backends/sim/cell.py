"""The sim cell: one PyBullet world shared by the sim robot, gripper and camera."""
from __future__ import annotations

import numpy as np

from remp_robot.backends.sim.camera import SimCamera
from remp_robot.backends.sim.robot import SimRobot
from remp_robot.backends.sim.vacuum import SimVacuumGripper
from remp_robot.backends.sim.world import SimWorld
from remp_robot.config import Config
from remp_robot.model.scene import Scene


class SimCell:
    """Builds the world on :meth:`connect` (not before) with the objects at ``state``.

    ``robot``, ``gripper`` and ``camera`` implement the backend interfaces; ``world``
    gives the simulator's ground truth, which only tests, benchmarks and the ``sim``
    command's report may read (perception never does).
    """

    def __init__(self, scene: Scene, cfg: Config, state: np.ndarray | None = None, gui: bool = False,
                 seed: int = 0):
        self.scene = scene
        self.cfg = cfg
        self.state0 = scene.start_state if state is None else np.asarray(state, dtype=float)
        self.gui = gui
        self.world: SimWorld | None = None
        rng = np.random.default_rng(seed)
        self.robot = SimRobot(self._world, cfg.robot_time.wrist_speed_rad_s)
        self.gripper = SimVacuumGripper(self._world, cfg.gripper, cfg.sim)
        self.camera = SimCamera(self._world, cfg.camera, cfg.sim, rng)

    def _world(self) -> SimWorld:
        if self.world is None:
            raise RuntimeError("SimCell.connect() first")
        return self.world

    def connect(self) -> "SimCell":
        if self.world is None:
            self.world = SimWorld(self.scene, self.state0, self.cfg, gui=self.gui)
        for part in (self.robot, self.gripper, self.camera):
            part.connect()
        return self

    def disconnect(self) -> None:
        for part in (self.camera, self.gripper, self.robot):
            if part.is_connected:
                part.disconnect()
        if self.world is not None:
            self.world.close()
            self.world = None

    def __enter__(self) -> "SimCell":
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.disconnect()
