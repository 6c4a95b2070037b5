"""The lab cell from the config: the arm (inside the safety fence), the VGC-10, the D455.

Each driver takes its own config section unchanged (``ur``, ``vgc10``, ``realsense``);
the table and the fence come from ``cell``.  Nothing is opened before :meth:`URCell.connect`;
``disconnect`` closes what was opened and never releases the vacuum (an object may be held).
"""
from __future__ import annotations

from remp_robot.backends.cell import CellOptions, CellParts, Table
from remp_robot.backends.safety import Fence, SafeRobot
from remp_robot.backends.ur.arm import URRobot
from remp_robot.backends.ur.realsense import RealSenseCamera
from remp_robot.backends.ur.vgc10 import VGC10Gripper
from remp_robot.config import Config
from remp_robot.model.robot import UR5E


class URCell(CellParts):
    """``robot`` (a :class:`SafeRobot` around :class:`URRobot`, ``arm``), ``gripper``, ``camera``."""

    name = "ur"

    def __init__(self, cfg: Config, host: str | None = None):
        ur = cfg.ur.model_copy(update={"host": host}) if host else cfg.ur
        self.table = Table.from_config(cfg)
        self.model = UR5E.with_tool(cfg.cell.tcp_length_m)
        self.fence = Fence.around_table(cfg)
        self.arm = URRobot(ur, tcp_length_m=cfg.cell.tcp_length_m)
        self.robot = SafeRobot(self.arm, self.fence, fk=self.model.fk_tcp)
        self.gripper = VGC10Gripper(cfg.vgc10, cfg.gripper)
        self.camera = RealSenseCamera(cfg.realsense, cfg.camera)
        self.host = ur.host

    def describe(self) -> str:
        return f"the arm at {self.host}"


def make_ur_cell(cfg: Config, options: CellOptions) -> URCell:
    return URCell(cfg, options.host)
