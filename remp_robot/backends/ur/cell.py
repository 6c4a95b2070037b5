"""The lab cell from the config: the arm (inside the safety fence), the VGC-10, the D455.

Nothing is opened before :meth:`URCell.connect`; ``disconnect`` closes what was opened
and never releases the vacuum (an object may be held).
"""
from __future__ import annotations

import logging

from remp_robot.backends.interfaces import BackendError
from remp_robot.backends.ur.arm import URConnection, URRobot
from remp_robot.backends.ur.realsense import RealSenseCamera, RealSenseSettings
from remp_robot.backends.ur.vgc10 import VGC10Gripper, VGC10Settings
from remp_robot.config import Config
from remp_robot.errors import ConfigError
from remp_robot.execution.fence import FenceSettings, SafeRobot, ur5e_tcp_fk
from remp_robot.model.scene import Workspace

log = logging.getLogger(__name__)


def fence_settings(cfg: Config, workspace: Workspace) -> FenceSettings:
    c, f = cfg.cell, cfg.fence
    return FenceSettings.from_workspace(workspace.width, workspace.depth, c.workspace_in_base, c.fence_margin_m,
                                        c.fence_max_z_m, min_z_m=f.min_z_m,
                                        max_linear_speed_m_s=f.max_linear_speed_m_s,
                                        max_joint_speed_rad_s=f.max_joint_speed_rad_s)


class URCell:
    """``robot`` (a :class:`SafeRobot` around :class:`URRobot`), ``gripper``, ``camera``."""

    def __init__(self, cfg: Config, workspace: Workspace, host: str | None = None):
        host = host or cfg.ur.host
        if not host:
            raise ConfigError("--backend ur needs the robot's address: --robot-ip IP or ur.host in the config")
        u = cfg.ur
        self.arm = URRobot(URConnection(host, u.timeout_s, u.frequency_hz, cfg.cell.tcp_length_m, u.payload_kg,
                                        tuple(u.payload_cog_m), u.poll_s, u.stop_decel_m_s2, u.stop_decel_rad_s2,
                                        u.move_timeout_margin_s, require_remote_control=u.require_remote_control))
        self.fence = fence_settings(cfg, workspace)
        self.robot = SafeRobot(self.arm, self.fence, fk=ur5e_tcp_fk(cfg.cell.tcp_length_m))
        v, g = cfg.vgc10, cfg.gripper
        self.gripper = VGC10Gripper(VGC10Settings(v.host, v.port, v.unit_id, v.timeout_s, g.confirm_pct, v.hold_pct,
                                                  g.confirm_timeout_s, v.release_pct, v.release_timeout_s))
        r, cam = cfg.realsense, cfg.camera
        self.camera = RealSenseCamera(RealSenseSettings(r.serial, cam.width, cam.height, r.fps, r.visual_preset,
                                                        r.warmup_frames, r.frame_timeout_s))
        self.host = host

    def connect(self) -> "URCell":
        opened = []
        try:
            for part in (self.robot, self.gripper, self.camera):
                part.connect()
                opened.append(part)
        except BackendError:
            for part in reversed(opened):
                part.disconnect()
            raise
        return self

    def disconnect(self) -> None:
        for part in (self.camera, self.gripper, self.robot):
            if part.is_connected:
                try:
                    part.disconnect()
                except BackendError as e:  # closing must not hide why we stopped
                    log.warning("disconnecting %s: %s", type(part).__name__, e)

    def __enter__(self) -> "URCell":
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.disconnect()
