"""Rigid 3-D transforms as 4x4 numpy arrays, and UR-style 6-vectors ``[x, y, z, rx, ry, rz]``.

Names follow ``T_<child>_in_<parent>``: ``T_tcp_in_base @ p_tcp`` gives ``p`` in the base
frame.  A 6-vector pose is a translation (m) and a rotation vector (axis * angle, rad),
the convention of UR's controller and RTDE.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


def rotvec_to_matrix(rv) -> np.ndarray:
    """Rotation vector (3,) (axis * angle, rad) to a 3x3 rotation matrix."""
    return Rotation.from_rotvec(np.asarray(rv, dtype=float)).as_matrix()


def matrix_to_rotvec(R) -> np.ndarray:
    """A 3x3 rotation matrix to its rotation vector (angle in [0, pi])."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()


def make_T(R=None, t=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def pose6_to_T(pose) -> np.ndarray:
    """``[x, y, z, rx, ry, rz]`` to a 4x4 transform."""
    pose = np.asarray(pose, dtype=float)
    return make_T(rotvec_to_matrix(pose[3:6]), pose[:3])


def T_to_pose6(T) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[:3, 3], matrix_to_rotvec(T[:3, :3])])


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def invert(T) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    return make_T(R.T, -R.T @ t)


def xyzyaw_to_T(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    return make_T(rot_z(yaw), [x, y, z])


def quat_xyzw_to_matrix(q) -> np.ndarray:
    """A unit quaternion ``[x, y, z, w]`` (PyBullet's and ROS's order) to a 3x3 matrix."""
    return Rotation.from_quat(np.asarray(q, dtype=float)).as_matrix()


def matrix_to_quat_xyzw(R) -> np.ndarray:
    """A 3x3 rotation matrix to a unit quaternion ``[x, y, z, w]``."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()


def rotation_angle_between(Ra, Rb) -> float:
    """Angle (rad) of the rotation that takes ``Ra`` to ``Rb``."""
    return float(Rotation.from_matrix(np.asarray(Ra, dtype=float).T @ np.asarray(Rb, dtype=float)).magnitude())
