"""Robot poses for calibration: the camera looking at the board from varied angles.

Each pose puts the camera (by the hand-eye value in the config, only a rough guess
before calibration) at a distance from a target point on the board, tilted away from
looking straight down by 10-30 deg about both table axes, rolled about its optical axis,
with the whole board in the image.  Hand-eye calibration needs rotations about
non-parallel axes between the views; the quadrants of the tilt alternate so that
consecutive views differ on both axes.  Views straight down with the image axes along
the board's edges are avoided (their corners are the least precise).

Reachability is the robot's business: a pose the arm cannot reach comes back
``UNREACHABLE`` from the move and is skipped by the collection.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from remp_robot.calibration.board import BoardSpec
from remp_robot.config import Config
from remp_robot.execution.survey import R_DOWN, tcp_pose_for_camera
from remp_robot.model.frame import Intrinsics
from remp_robot.model.transform import invert, make_T, rot_x, rot_y, rot_z

@dataclass(frozen=True)
class ViewSpec:
    tilt_x_rad: float
    tilt_y_rad: float
    roll_rad: float
    distance_m: float

    def camera_in_workspace(self, target_ws) -> np.ndarray:
        R = rot_x(self.tilt_x_rad) @ rot_y(self.tilt_y_rad) @ R_DOWN @ rot_z(self.roll_rad)
        return make_T(R, np.asarray(target_ws, dtype=float) - R[:, 2] * self.distance_m)


def board_in_view(corners_ws: np.ndarray, T_camera_in_workspace: np.ndarray, k: Intrinsics,
                  margin_px: float) -> bool:
    pc = (invert(T_camera_in_workspace) @ np.c_[corners_ws, np.ones(len(corners_ws))].T).T[:, :3]
    if np.any(pc[:, 2] <= 0.05):
        return False
    u = k.fx * pc[:, 0] / pc[:, 2] + k.cx
    v = k.fy * pc[:, 1] / pc[:, 2] + k.cy
    return bool(np.all((u >= margin_px) & (u <= k.width - margin_px) & (v >= margin_px) & (v <= k.height - margin_px)))


def view_specs(n: int, seed: int = 0, tilt_deg: tuple[float, float] = (10.0, 30.0),
               distance_m: tuple[float, float] = (0.32, 0.45), roll_deg: float = 35.0) -> list[ViewSpec]:
    """``n`` varied views: tilt magnitudes in ``tilt_deg`` about both axes, the sign
    quadrant cycling (+,+), (-,-), (+,-), (-,+), a roll in +-``roll_deg`` kept 5 deg or
    more away from 0, and distances in ``distance_m``."""
    rng = np.random.default_rng(seed)
    quadrants = [(1, 1), (-1, -1), (1, -1), (-1, 1)]
    out = []
    for i in range(n):
        sx, sy = quadrants[i % 4]
        a = math.radians(rng.uniform(*tilt_deg))
        b = math.radians(rng.uniform(*tilt_deg))
        roll = math.radians(rng.uniform(5.0, roll_deg)) * (1 if (i + i // 4) % 2 == 0 else -1)
        out.append(ViewSpec(sx * a, sy * b, roll, float(rng.uniform(*distance_m))))
    return out


def calibration_poses(cfg: Config, spec: BoardSpec, T_board_in_workspace: np.ndarray, n: int, seed: int = 0,
                      margin_px: float = 20.0, **kw) -> list[tuple[tuple[float, ...], ViewSpec]]:
    """Up to ``n`` TCP poses (base frame) with the board centre in view, whole board in
    the image (by the configured hand-eye value).  Candidates that would lose the board
    are replaced (at most 20 n tries)."""
    w, h = spec.size_m
    target = (T_board_in_workspace @ np.array([w / 2, h / 2, 0.0, 1.0]))[:3]
    board_box = np.array([[0, 0, 0, 1], [w, 0, 0, 1], [w, h, 0, 1], [0, h, 0, 1]], dtype=float)
    corners = (T_board_in_workspace @ board_box.T).T[:, :3]
    k = Intrinsics(cfg.camera.width, cfg.camera.height, cfg.camera.fx, cfg.camera.fy, cfg.camera.cx, cfg.camera.cy)
    out: list[tuple[tuple[float, ...], ViewSpec]] = []
    tries = 0
    batch = 0
    while len(out) < n and tries < 20 * max(n, 1):
        for vs in view_specs(n, seed + 7919 * batch, **kw):
            tries += 1
            T_cam = vs.camera_in_workspace(target)
            if board_in_view(corners, T_cam, k, margin_px):
                out.append((tcp_pose_for_camera(cfg, T_cam), vs))
                if len(out) == n:
                    break
        batch += 1
    return out
