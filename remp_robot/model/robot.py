"""The arm's kinematic model: the UR5e's DH table, joint limits and forward kinematics.

One home for the robot model (numpy only): the sim builds its URDF from it, the safety
fence checks joint moves through its FK, the dry-run robot reports its TCP with it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from remp_robot.model.transform import make_T, rot_x, rot_z


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH: ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``."""
    return make_T(rot_z(theta)) @ make_T(rot_x(alpha), [a, 0.0, d])


@dataclass(frozen=True)
class RobotModel:
    """A 6-axis arm by its standard DH table (m, rad), its limits and its tool.

    ``tcp_length_m``: the TCP along the flange's z axis (0: the flange itself)."""

    name: str
    dh_a: tuple[float, ...]
    dh_d: tuple[float, ...]
    dh_alpha: tuple[float, ...]
    joint_limit_rad: float
    joint_speed_rad_s: float
    tcp_length_m: float = 0.0

    def with_tool(self, tcp_length_m: float) -> "RobotModel":
        return replace(self, tcp_length_m=float(tcp_length_m))

    def fk_flange(self, q) -> np.ndarray:
        """Flange pose in the base frame (4x4) for joint angles ``q`` (6,)."""
        T = np.eye(4)
        for i in range(6):
            T = T @ dh_transform(float(q[i]), self.dh_d[i], self.dh_a[i], self.dh_alpha[i])
        return T

    def fk_tcp(self, q) -> np.ndarray:
        """TCP pose in the base frame (4x4): the flange plus the tool along flange z."""
        return self.fk_flange(q) @ make_T(None, [0.0, 0.0, self.tcp_length_m])


# Universal Robots, "DH parameters for calculations of kinematics and dynamics" (UR5e);
# every joint +-360 deg at up to 180 deg/s.
UR5E = RobotModel("ur5e", dh_a=(0.0, -0.425, -0.3922, 0.0, 0.0, 0.0), dh_d=(0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996),
                  dh_alpha=(math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0),
                  joint_limit_rad=2.0 * math.pi, joint_speed_rad_s=math.pi)
