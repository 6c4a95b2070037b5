"""Calibration runs in the sim cell: an empty table (or a given case) with the board on it.

Only the collection happens here; the solves (:mod:`hand_eye`, :mod:`table`) see the
same data a lab run would give them.  The simulator's truth (the camera's true mounting,
the table's true place) is passed along for evaluation only.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from remp_robot.calibration.board import BoardSpec
from remp_robot.calibration.hand_eye import HandEyeData, collect
from remp_robot.calibration.poses import calibration_poses
from remp_robot.calibration.sim_board import add_board, default_board_pose
from remp_robot.config import Config
from remp_robot.model.scene import Scene, Workspace


def empty_scene(cfg: Config = Config()) -> Scene:
    """The cell's table (``cell.workspace_size_m``) with nothing on it."""
    return Scene("calibration", Workspace(*cfg.cell.workspace_size_m), ())


def collect_in_sim(cfg: Config, n_poses: int, spec: BoardSpec = BoardSpec(), scene: Scene | None = None,
                   T_board_in_workspace: np.ndarray | None = None, seed: int = 0,
                   progress: Callable[[str], None] | None = None) -> tuple[HandEyeData, list[str], np.ndarray]:
    """Put the board on the sim table and collect views from ``n_poses`` generated poses.

    Returns the data (with the sim's truth attached for evaluation), the skipped poses
    and the board's pose in the workspace."""
    from remp_robot.backends.cell import make_cell

    scene = scene or empty_scene(cfg)
    T_board = default_board_pose(spec, scene.workspace) if T_board_in_workspace is None else T_board_in_workspace
    poses = calibration_poses(cfg, spec, T_board, n_poses, seed=seed)
    with make_cell("sim", cfg, scene=scene, seed=seed) as cell:
        add_board(cell.world, spec, T_board)
        views, skipped = collect(cell.robot, cell.camera, cfg, [p for p, _ in poses], progress)
    truth = {"camera_in_flange_true": [float(v) for v in cfg.sim.camera_in_flange_true],
             "workspace_in_base": [float(v) for v in cfg.cell.workspace_in_base],
             "T_board_in_workspace": np.asarray(T_board).tolist()}
    return HandEyeData(spec, cfg.cell.tcp_length_m, views, "sim", truth), skipped, T_board
