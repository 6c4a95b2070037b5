"""Calibration runs: views of the board collected on a cell, the solves and their results.

- :func:`collect`: visit TCP poses on any robot and grab a frame at each one;
- :func:`collect_on_cell`: the generated poses around a board lying at a known place,
  on a connected cell (the lab cell, or a sim cell with the board added);
- :func:`collect_in_sim`: the same on a sim cell with the board put on its table, the
  simulator's truth attached for evaluation only;
- :func:`hand_eye_run`, :func:`table_run_from_board`, :func:`table_run_from_points`:
  solve, write the config fragment, and hand back what ``calibrate`` reports.

The ``calibrate`` verbs parse, pick the cell and emit; nothing of the procedure is theirs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from remp_robot.backends.commands import MoveLinear
from remp_robot.backends.interfaces import Camera, Robot
from remp_robot.calibration.board import BoardSpec, default_board_pose
from remp_robot.calibration.hand_eye import CalibrationFailed, HandEyeData, View, hand_eye_yaml, pose_error, solve
from remp_robot.calibration.poses import calibration_poses
from remp_robot.calibration.table import (TableResult, board_in_base_per_view, table_error, table_yaml,
                                          workspace_from_board)
from remp_robot.config import PROFILE_CALIBRATIONS, CellProfile, Config, read_fragment
from remp_robot.execution.survey import grab_frame
from remp_robot.model.files import atomic_write
from remp_robot.model.scene import Scene, Workspace
from remp_robot.model.transform import pose6_to_T

Progress = Callable[[str], None]


def collect(robot: Robot, camera: Camera, cfg: Config, tcp_poses: Sequence[Sequence[float]],
            progress: Progress | None = None) -> tuple[list[View], list[str]]:
    """Visit every pose (moveL) and grab a frame there; unreachable poses are skipped.

    Returns the views and one line per skipped pose."""
    rt = cfg.robot_time
    views: list[View] = []
    skipped: list[str] = []
    for i, pose in enumerate(tcp_poses):
        res = robot.move_linear(MoveLinear((tuple(float(v) for v in pose),), rt.speed_m_s, rt.accel_m_s2))
        if not res.ok:
            skipped.append(f"pose {i}: {res.status.value}: {res.message}")
            if progress:
                progress(f"pose {i}: skipped ({res.status.value})")
            continue
        frame = grab_frame(camera, robot, cfg)
        views.append(View(np.asarray(frame.extra["tcp_pose_in_base"], dtype=float), frame, f"view-{len(views):02d}"))
        if progress:
            progress(f"pose {i}: frame {len(views)}")
    return views, skipped


def collect_on_cell(cell, cfg: Config, spec: BoardSpec, T_board_in_workspace: np.ndarray, n_poses: int,
                    seed: int = 0, progress: Progress | None = None, backend: str = "ur",
                    before_motion: Callable[[int], None] | None = None) -> tuple[HandEyeData, list[str]]:
    """Views of the board lying at ``T_board_in_workspace`` from ``n_poses`` generated poses
    on a connected cell.  ``before_motion(n)`` runs before the first move (the operator's
    confirmation); on Ctrl-C (any ``KeyboardInterrupt``) the arm is stopped and it goes on."""
    poses = [p for p, _ in calibration_poses(cfg, spec, T_board_in_workspace, n_poses, seed=seed)]
    if before_motion is not None:
        before_motion(len(poses))
    try:
        views, skipped = collect(cell.robot, cell.camera, cfg, poses, progress)
    except KeyboardInterrupt:
        cell.robot.stop()
        raise
    return HandEyeData(spec, cfg.cell.tcp_length_m, views, backend, None), skipped


def empty_scene(cfg: Config = Config()) -> Scene:
    """The cell's table (``cell.workspace_size_m``) with nothing on it."""
    return Scene("calibration", Workspace(*cfg.cell.workspace_size_m), ())


def collect_in_sim(cfg: Config, n_poses: int, spec: BoardSpec = BoardSpec(),
                   T_board_in_workspace: np.ndarray | None = None, seed: int = 0,
                   progress: Progress | None = None) -> tuple[HandEyeData, list[str], np.ndarray]:
    """The board on the sim's empty table (centred by default) and views of it.

    Returns the data (the sim's truth attached for evaluation), the skipped poses and
    the board's pose in the workspace."""
    from remp_robot.backends.cell import make_cell, true_world
    from remp_robot.calibration.sim_board import add_board

    scene = empty_scene(cfg)
    T_board = default_board_pose(spec, scene.workspace) if T_board_in_workspace is None else T_board_in_workspace
    with make_cell("sim", cfg, scene=scene, seed=seed) as cell:
        add_board(true_world(cell), spec, T_board)
        data, skipped = collect_on_cell(cell, cfg, spec, T_board, n_poses, seed, progress, backend="sim")
    data.sim_truth = {"camera_in_flange_true": [float(v) for v in cfg.sim.camera_in_flange_true],
                      "workspace_in_base": [float(v) for v in cfg.cell.workspace_in_base],
                      "T_board_in_workspace": np.asarray(T_board).tolist()}
    return data, skipped, T_board


@dataclass
class CalibrationRun:
    """What a calibration reports: the JSON payload, a human summary, and the error that
    kept it from a result (``None`` when the fragment was written)."""

    payload: dict = field(default_factory=dict)
    summary: str = ""
    error: str | None = None
    notes: list[str] = field(default_factory=list)  # lines after the summary

    def text(self) -> str:
        return "\n".join([self.summary, *(f"  {n}" for n in self.notes)])

    def failed(self, message: str, **keys) -> "CalibrationRun":
        self.payload.update(keys, error=message)
        self.error = message
        return self


def write_result(out: Path | CellProfile, kind: str, text: str, run: CalibrationRun) -> Path:
    """Write a calibration's fragment to a file, or into a cell profile, where the result
    it replaces is kept under ``history/`` with its date and figures (named in the run's
    payload as ``previous`` and in its summary)."""
    if not isinstance(out, CellProfile):
        return atomic_write(out, text)
    path, previous = out.store(PROFILE_CALIBRATIONS[kind], text)
    run.payload["previous"] = str(previous) if previous else None
    if previous is not None:
        prov = read_fragment(previous).provenance or {}
        run.notes.append(f"the previous {kind} result ({prov.get('date', 'undated')}; "
                         f"{prov.get('quality', 'no figures')}) is kept as {previous}")
    return path


def _truth_error(run: CalibrationRun, em: float, er: float, what: str, notes: list[str]) -> None:
    run.payload.update(ground_truth_error_m=em, ground_truth_error_rad=er)
    notes.append(f"sim: {em * 1e3:.3f} mm / {math.degrees(er):.4f} deg {what}")


def hand_eye_run(data: HandEyeData, out: Path | CellProfile, source: str, skipped: Sequence[str] = (),
                 data_dir: Path | None = None, backend: str = "sim") -> CalibrationRun:
    """Solve the hand-eye data and write ``cell.camera_in_flange`` to ``out``."""
    truth = (data.sim_truth or {}).get("camera_in_flange_true")
    run = CalibrationRun({"residual": None, "backend": data.backend or backend, "views_given": len(data.views),
                          "skipped_poses": list(skipped), "data_dir": str(data_dir) if data_dir else None})
    if truth is not None:
        run.payload.update(ground_truth_error_m=None, ground_truth_error_rad=None)
    try:
        result = solve(data)
    except CalibrationFailed as e:
        return run.failed(str(e))
    b = result.best
    notes: list[str] = []
    if truth is not None:
        em, er = pose_error(b.T_camera_in_flange, pose6_to_T(np.asarray(truth, dtype=float)))
        _truth_error(run, em, er, "from the sim's true mounting (sim.camera_in_flange_true)", notes)
    path = write_result(out, "hand-eye", hand_eye_yaml(result, source, notes), run)
    run.payload.update({
        "residual": b.residual_m, "residual_m": b.residual_m, "residual_rad": b.residual_rad, "method": b.method,
        "camera_in_flange": result.camera_in_flange, "methods": {m: r.to_json() for m, r in result.methods.items()},
        "views_used": len(result.views_used), "views_rejected": result.views_rejected,
        "reprojection_px": result.reprojection_px, "path": str(path),
    })
    run.summary = (f"hand-eye: {b.method}, AX = XB residual {b.residual_m * 1e3:.3f} mm / "
                   f"{math.degrees(b.residual_rad):.4f} deg over {len(result.views_used)} views -> {path}")
    if truth is not None:
        run.summary += f"\n  vs the sim's true mounting: {em * 1e3:.3f} mm, {math.degrees(er):.4f} deg"
    return run


def table_run_from_board(data: HandEyeData, T_board_in_workspace: np.ndarray, cfg: Config, out: Path | CellProfile,
                         source: str,
                         payload: dict | None = None) -> CalibrationRun:
    """The workspace frame from views of the board lying at ``T_board_in_workspace``,
    through the configured hand-eye (``cell.camera_in_flange``); written to ``out``."""
    run = CalibrationRun(dict(payload or {}))
    truth = (data.sim_truth or {}).get("workspace_in_base")
    if truth is not None:
        run.payload.update(ground_truth_error_m=None, ground_truth_error_rad=None)
    seen, rejected = board_in_base_per_view(data, pose6_to_T(cfg.cell.camera_in_flange))
    run.payload["views_rejected"] = rejected
    if not seen:
        return run.failed(f"the board was found in none of the {len(data.views)} views", workspace_in_base=None)
    return _table_result(run, workspace_from_board(seen, T_board_in_workspace), out, source, truth)


def table_run_from_points(points: Sequence[Sequence[float]], out: Path | CellProfile) -> CalibrationRun:
    """The workspace frame from three taught TCP points (origin, +x, y > 0); no robot."""
    from remp_robot.calibration.table import workspace_from_points

    return _table_result(CalibrationRun({"backend": None}), workspace_from_points(*points), out, "three points", None)


def _table_result(run: CalibrationRun, result: TableResult, out: Path | CellProfile, source: str,
                  truth) -> CalibrationRun:
    notes: list[str] = []
    if truth is not None:
        em, er = table_error(result.workspace_in_base, truth)
        _truth_error(run, em, er, "(yaw) from the sim's table", notes)
    path = write_result(out, "table", table_yaml(result, source, notes), run)
    run.payload.update(result.to_json(), path=str(path))
    x, y, z, yaw = result.workspace_in_base
    run.summary = (f"table ({result.source}): workspace_in_base [{x:.4f}, {y:.4f}, {z:.4f}, {yaw:.4f}], tilt "
                   f"{math.degrees(result.tilt_rad):.3f} deg -> {path}")
    if truth is not None:
        run.summary += f"\n  vs the sim's table: {em * 1e3:.3f} mm, {math.degrees(er):.4f} deg"
    return run
