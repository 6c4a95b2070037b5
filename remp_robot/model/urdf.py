"""The UR5e's URDF, written from the robot model's DH table (:data:`remp_robot.model.robot.UR5E`).

No UR5e model ships with PyPI or pybullet_data, so the cell's URDF is written here: joint
``i`` rotates about the z axis of DH frame ``i-1`` and the fixed part
``Tz(d_i) Tx(a_i) Rx(alpha_i)`` of each DH transform becomes the origin of the next joint, so the URDF's forward kinematics equal the DH model by construction (a test
checks it against ``UR5E.fk_flange``).  Collision shapes are capsules along each link's
kinematic segment; the VGC-10 (a box and two cups) and the D455 camera hang off the
flange.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from remp_robot.model.robot import UR5E

DH_A, DH_D, DH_ALPHA = UR5E.dh_a, UR5E.dh_d, UR5E.dh_alpha
JOINT_LIMIT_RAD, JOINT_SPEED_RAD_S = UR5E.joint_limit_rad, UR5E.joint_speed_rad_s
LINK_MASS_KG = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)
JOINT_TORQUE_NM = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
LINK_RADIUS_M = (0.06, 0.054, 0.04, 0.038, 0.038, 0.032)
JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")


@dataclass(frozen=True)
class ToolGeometry:
    """The VGC-10 with two cups, as mounted on the flange (metres).

    The TCP is the midpoint between the two cup tips, ``tcp_length_m`` along the flange's
    z axis; the cups sit ``cup_spacing_m`` apart along the flange's x axis.
    """

    tcp_length_m: float
    cup_spacing_m: float
    cup_radius_m: float
    body_size_m: tuple[float, float, float] = (0.101, 0.101, 0.072)


def _origin(xyz, rpy=(0.0, 0.0, 0.0)) -> str:
    return (f'<origin xyz="{xyz[0]:.6f} {xyz[1]:.6f} {xyz[2]:.6f}" '
            f'rpy="{rpy[0]:.6f} {rpy[1]:.6f} {rpy[2]:.6f}"/>')


def _rpy_of(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z) of a rotation matrix."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # gimbal lock (a link along x): yaw 0 is as good
        return Rotation.from_matrix(R).as_euler("xyz")


def _inertial(mass: float, com, r: float = 0.05) -> str:
    i = max(1e-4, 0.4 * mass * r * r)
    return (f'<inertial>{_origin(com)}<mass value="{mass:.4f}"/>'
            f'<inertia ixx="{i:.6f}" ixy="0" ixz="0" iyy="{i:.6f}" iyz="0" izz="{i:.6f}"/></inertial>')


def _shape(origin: str, geom: str, material: str | None) -> str:
    """A visual (with ``material``) and the same collision shape; ``material`` None: visual only."""
    visual = f'<visual>{origin}{geom}<material name="{material or "tool_black"}"/></visual>'
    return visual if material is None else visual + f"<collision>{origin}{geom}</collision>"


def _fixed(name: str, parent: str, origin: str, child: str | None = None) -> str:
    """The fixed joint ``<name>_joint`` from ``parent`` to ``child`` (default: the link ``name``)."""
    return (f'<joint name="{name}_joint" type="fixed"><parent link="{parent}"/><child link="{child or name}"/>'
            f'{origin}</joint>')


def _capsule_along(vec, radius: float) -> str:
    """Visual + collision capsule from the link origin to ``vec``."""
    vec = np.asarray(vec, dtype=float)
    length = float(np.linalg.norm(vec))
    if length < 1e-6:
        return ""
    R = Rotation.align_vectors([vec / length], [[0.0, 0.0, 1.0]])[0].as_matrix()  # +z onto the segment
    return _shape(_origin(vec / 2.0, _rpy_of(R)),
                  f'<geometry><capsule radius="{radius:.4f}" length="{length:.4f}"/></geometry>', "ur_grey")


def urdf_text(tool: ToolGeometry, T_camera_in_flange: np.ndarray) -> str:
    """The cell's arm + gripper + camera URDF.

    Links: ``base_link``, ``shoulder_pan_link`` … ``wrist_3_link`` (DH frames),
    ``flange``, ``vgc10`` (gripper body), ``cup_a``/``cup_b``, ``tcp`` and
    ``camera_optical`` (OpenCV camera frame: z out of the lens).
    """
    parts = ['<?xml version="1.0"?>', '<robot name="ur5e_vgc10">',
             '<material name="ur_grey"><color rgba="0.6 0.62 0.65 1"/></material>',
             '<material name="tool_black"><color rgba="0.15 0.15 0.15 1"/></material>',
             '<link name="base_link">' + _inertial(4.0, (0, 0, 0.03))
             + _shape('<origin xyz="0 0 0.045"/>', '<geometry><cylinder radius="0.075" length="0.09"/></geometry>',
                      "ur_grey") + '</link>']
    parent = "base_link"
    for i in range(6):
        name = f"{JOINT_NAMES[i]}_link"
        seg = (DH_A[i], 0.0, DH_D[i])
        com = (DH_A[i] / 2.0, 0.0, DH_D[i] / 2.0)
        parts.append(f'<link name="{name}">{_inertial(LINK_MASS_KG[i], com)}{_capsule_along(seg, LINK_RADIUS_M[i])}</link>')
        if i == 0:
            origin = _origin((0.0, 0.0, 0.0))
        else:
            origin = _origin((DH_A[i - 1], 0.0, DH_D[i - 1]), (DH_ALPHA[i - 1], 0.0, 0.0))
        parts.append(
            f'<joint name="{JOINT_NAMES[i]}_joint" type="revolute"><parent link="{parent}"/><child link="{name}"/>'
            f'{origin}<axis xyz="0 0 1"/>'
            f'<limit lower="{-JOINT_LIMIT_RAD:.6f}" upper="{JOINT_LIMIT_RAD:.6f}" '
            f'effort="{JOINT_TORQUE_NM[i]}" velocity="{JOINT_SPEED_RAD_S:.6f}"/>'
            f'<dynamics damping="0.5"/></joint>')
        parent = name
    # Flange: the fixed part of the last DH transform.
    parts.append('<link name="flange">' + _inertial(0.01, (0, 0, 0)) + "</link>")
    parts.append(_fixed("flange", "wrist_3_link", _origin((DH_A[5], 0.0, DH_D[5]), (DH_ALPHA[5], 0.0, 0.0))))
    bx, by, bz = tool.body_size_m
    body = f'<geometry><box size="{bx:.4f} {by:.4f} {bz:.4f}"/></geometry>'
    parts.append('<link name="vgc10">' + _inertial(0.814, (0, 0, bz / 2)) + _shape(_origin((0, 0, bz / 2)), body,
                                                                                  "tool_black") + "</link>")
    parts.append(_fixed("vgc10", "flange", _origin((0, 0, 0))))
    cup_len = tool.tcp_length_m - bz
    for side, sign in (("a", 1.0), ("b", -1.0)):
        x = sign * tool.cup_spacing_m / 2.0
        geom = f'<geometry><cylinder radius="{tool.cup_radius_m:.4f}" length="{cup_len:.4f}"/></geometry>'
        parts.append(f'<link name="cup_{side}">' + _inertial(0.02, (0, 0, 0))
                     + _shape(_origin((0, 0, -cup_len / 2)), geom, "tool_black") + "</link>")
        # cup_<side> frame: at the cup tip, z along the tool axis.
        parts.append(_fixed(f"cup_{side}", "flange", _origin((x, 0.0, tool.tcp_length_m))))
    parts.append('<link name="tcp">' + _inertial(0.001, (0, 0, 0)) + "</link>")
    parts.append(_fixed("tcp", "flange", _origin((0, 0, tool.tcp_length_m))))
    T = np.asarray(T_camera_in_flange, dtype=float)
    cam_box = '<geometry><box size="0.124 0.029 0.026"/></geometry>'  # D455 body
    parts.append('<link name="camera_optical">' + _inertial(0.4, (0, 0, 0))
                 + _shape(_origin((0, 0, -0.013)), cam_box, None) + "</link>")
    parts.append(_fixed("camera", "flange", _origin(T[:3, 3], _rpy_of(T[:3, :3])), "camera_optical"))
    parts.append("</robot>")
    return "\n".join(parts)
