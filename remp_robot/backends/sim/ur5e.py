"""The UR5e's URDF for the PyBullet cell: written by :mod:`remp_robot.model.urdf` (from the
DH table, so the session's viewer can ship the same arm without importing the simulator)."""
from remp_robot.model.urdf import (DH_A, DH_ALPHA, DH_D, JOINT_LIMIT_RAD, JOINT_NAMES, JOINT_SPEED_RAD_S,  # noqa: F401
                                   JOINT_TORQUE_NM, LINK_MASS_KG, LINK_RADIUS_M, ToolGeometry, urdf_text)
