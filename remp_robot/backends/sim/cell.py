"""The sim cell: one PyBullet world shared by the sim robot (inside the fence), gripper and camera."""
from __future__ import annotations

import numpy as np

from remp_robot.backends.cell import CellOptions, CellParts, Table
from remp_robot.backends.safety import Fence, SafeRobot
from remp_robot.backends.sim.camera import SimCamera
from remp_robot.backends.sim.robot import SimRobot
from remp_robot.backends.sim.vacuum import SimVacuumGripper
from remp_robot.backends.sim.world import SimWorld
from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.model.robot import UR5E
from remp_robot.model.scene import Scene


class SimCell(CellParts):
    """Builds the world on :meth:`connect` (not before) with the objects at ``state``.

    ``robot`` (the fenced :class:`SimRobot`, ``arm`` unwrapped), ``gripper`` and
    ``camera`` implement the backend interfaces; ``world`` gives the simulator's ground
    truth, which only tests, benchmarks and the ``sim`` command's report may read
    (perception never does).  A case for another table than the config's is refused.
    """

    name = "sim"

    def __init__(self, scene: Scene, cfg: Config, state: np.ndarray | None = None, gui: bool = False,
                 seed: int = 0):
        self.table = Table.from_config(cfg)
        self.table.check(scene.workspace.width, scene.workspace.depth, f"case {scene.name!r}")
        self.scene = scene
        self.cfg = cfg
        self.state0 = scene.start_state if state is None else np.asarray(state, dtype=float)
        self.gui = gui
        self.world: SimWorld | None = None
        self.model = UR5E.with_tool(cfg.cell.tcp_length_m)
        self.fence = Fence.around_table(cfg)
        self.arm = SimRobot(self._world, cfg.robot_time.wrist_speed_rad_s)
        self.robot = SafeRobot(self.arm, self.fence, fk=self.model.fk_tcp)
        self.gripper = SimVacuumGripper(self._world, cfg.gripper, cfg.sim)
        self.camera = SimCamera(self._world, cfg.camera, cfg.sim, np.random.default_rng(seed))

    def _world(self) -> SimWorld:
        if self.world is None:
            raise RuntimeError("SimCell.connect() first")
        return self.world

    def connect(self) -> "SimCell":
        if self.world is None:
            self.world = SimWorld(self.scene, self.state0, self.cfg, gui=self.gui)
        try:
            return super().connect()
        except BaseException:
            self.disconnect()
            raise

    def disconnect(self) -> None:
        super().disconnect()
        if self.world is not None:
            self.world.close()
            self.world = None

    def describe(self) -> str:
        return f"the sim cell ({self.scene.name})"


def make_sim_cell(cfg: Config, options: CellOptions) -> SimCell:
    if options.scene is None:
        raise InputError("the sim cell needs a case (--scene SCENE) to set its table")
    return SimCell(options.scene, cfg, state=options.state, gui=options.gui, seed=options.seed)
