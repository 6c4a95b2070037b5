"""Table calibration: the workspace frame in the robot's base frame (``cell.workspace_in_base``).

Two ways:

* **Three taught points** (:func:`workspace_from_points`): the TCP (cup tips touching the
  table) at the workspace origin, at a point on its +x axis, and at any point of the
  table with y > 0, each read in the base frame (the pendant's TCP position).
* **The board** (:func:`workspace_from_board`): the board lies face up at a known place
  of the workspace (``T_board_in_workspace``); every view gives the board's pose in base
  (flange pose x hand-eye x board in camera), hence the workspace's.

``workspace_in_base`` is x, y, z and yaw: the table is taken as parallel to the base's
xy plane; the tilt found is reported so a user sees when that does not hold.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from remp_robot.calibration.hand_eye import fragment_yaml, now_utc
from remp_robot.errors import InputError
from remp_robot.model.pose import wrap_angle
from remp_robot.model.transform import make_T, rotation_angle_between

MIN_POINT_SPREAD_M = 0.02


@dataclass(frozen=True)
class TableResult:
    """``workspace_in_base`` (x, y, z, yaw), the table's tilt against the base xy plane
    (rad), the full measured frame, and the spread of the estimates (m, rad; 0 for points)."""

    workspace_in_base: tuple[float, float, float, float]
    tilt_rad: float
    T_workspace_in_base: np.ndarray
    spread_m: float = 0.0
    spread_rad: float = 0.0
    n: int = 3
    source: str = "points"  # points | board

    def to_json(self) -> dict:
        return {"workspace_in_base": list(self.workspace_in_base), "tilt_rad": self.tilt_rad,
                "spread_m": self.spread_m, "spread_rad": self.spread_rad, "n": self.n, "source": self.source}


def _project(T: np.ndarray) -> tuple[tuple[float, float, float, float], float]:
    """x, y, z, yaw of a frame, and its tilt (angle of its z axis to the base z axis)."""
    x_axis = T[:3, 0]
    yaw = math.atan2(x_axis[1], x_axis[0])
    tilt = math.acos(max(-1.0, min(1.0, float(T[2, 2]))))
    return (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), float(yaw)), tilt


def workspace_from_points(origin: Sequence[float], on_x: Sequence[float], in_plane: Sequence[float]) -> TableResult:
    """The workspace frame from three points in the base frame (see the module doc).

    x = towards ``on_x``; z = x cross (``in_plane`` - origin), normalised (the table's
    normal, up when ``in_plane`` has y > 0 in the workspace); y = z cross x.  Raises
    :class:`InputError` for points too close together or on one line, or a frame whose
    z points down (the third point on the wrong side, or the points mistyped)."""
    p0, p1, p2 = (np.asarray(v, dtype=float).reshape(3) for v in (origin, on_x, in_plane))
    if not all(np.all(np.isfinite(v)) for v in (p0, p1, p2)):
        raise InputError("table points must be finite numbers")
    dx, d2 = p1 - p0, p2 - p0
    if np.linalg.norm(dx) < MIN_POINT_SPREAD_M or np.linalg.norm(d2) < MIN_POINT_SPREAD_M:
        raise InputError(f"table points: the +x point and the third point must be at least "
                         f"{MIN_POINT_SPREAD_M * 100:.0f} cm from the origin")
    x = dx / np.linalg.norm(dx)
    z = np.cross(x, d2)
    if np.linalg.norm(z) < MIN_POINT_SPREAD_M * 0.5:
        raise InputError("table points: the three points lie (nearly) on one line")
    z /= np.linalg.norm(z)
    if z[2] < 0:
        raise InputError("table points: the third point is on the -y side of the x axis (or the table's "
                         "normal points down): teach it at y > 0 of the workspace")
    y = np.cross(z, x)
    T = make_T(np.column_stack([x, y, z]), p0)
    ws, tilt = _project(T)
    return TableResult(ws, tilt, T)


def workspace_from_board(T_board_in_base: Sequence[np.ndarray], T_board_in_workspace: np.ndarray) -> TableResult:
    """The workspace frame from the board's pose in base (one per view) and its known
    place in the workspace: ``T_ws_in_base = T_board_in_base @ inv(T_board_in_workspace)``,
    averaged over the views (positions by the mean, rotations by the chordal mean)."""
    from remp_robot.model.transform import invert

    Ts = [np.asarray(Tb, dtype=float) @ invert(T_board_in_workspace) for Tb in T_board_in_base]
    if not Ts:
        raise InputError("table calibration: no view of the board")
    t = np.mean([T[:3, 3] for T in Ts], axis=0)
    R = Rotation.from_matrix([T[:3, :3] for T in Ts]).mean().as_matrix()  # the chordal mean
    T = make_T(R, t)
    spread_m = float(np.mean([np.linalg.norm(Ti[:3, 3] - t) for Ti in Ts]))
    spread_rad = float(np.mean([rotation_angle_between(Ti[:3, :3], R) for Ti in Ts]))
    ws, tilt = _project(T)
    return TableResult(ws, tilt, T, spread_m, spread_rad, len(Ts), "board")


def board_in_base_per_view(data, T_camera_in_flange: np.ndarray) -> tuple[list[np.ndarray], dict[str, str]]:
    """The board's pose in base seen in each view of a hand-eye data set, through the
    given hand-eye transform; and the views where the board was not found."""
    from remp_robot.calibration.hand_eye import detect_views, flange_in_base

    good, rejected = detect_views(data)
    X = np.asarray(T_camera_in_flange, dtype=float)
    return [flange_in_base(v.tcp_pose_in_base, data.tcp_length_m) @ X @ bp.T_board_in_camera
            for v, bp in good], rejected


def table_error(measured: Sequence[float], true: Sequence[float]) -> tuple[float, float]:
    """Position (m) and yaw (rad, wrapped) difference of two ``workspace_in_base`` values."""
    m, t = np.asarray(measured, dtype=float), np.asarray(true, dtype=float)
    dyaw = wrap_angle(m[3] - t[3])
    return float(np.linalg.norm(m[:3] - t[:3])), abs(float(dyaw))


def table_yaml(result: TableResult, source: str, notes: Sequence[str] = ()) -> str:
    comments = [
        "Table calibration: the workspace frame in the robot's base frame, [x y z yaw] (m, rad).",
        f"Made by `remp-robot calibrate table` ({source}).",
        "Paste into a config, or pass this file with --config (a valid config fragment).",
        f"table tilt against the base xy plane {math.degrees(result.tilt_rad):.3f} deg (not modelled)",
    ]
    if result.source == "board":
        comments.append(f"spread over {result.n} views: {result.spread_m * 1e3:.3f} mm / "
                        f"{math.degrees(result.spread_rad):.4f} deg")
    comments += list(notes)
    quality = f"tilt {math.degrees(result.tilt_rad):.3f} deg"
    if result.source == "board":
        quality += (f", spread {result.spread_m * 1e3:.3f} mm / {math.degrees(result.spread_rad):.4f} deg over "
                    f"{result.n} views")
    else:
        quality += ", three taught points"
    prov = {"kind": "table", "date": now_utc(), "source": source, "quality": quality,
            "figures": {"tilt_rad": round(result.tilt_rad, 9), "spread_m": round(result.spread_m, 9),
                        "spread_rad": round(result.spread_rad, 9), "views": result.n, "method": result.source}}
    return fragment_yaml("cell", "workspace_in_base", result.workspace_in_base, comments, prov)
