"""``remp-robot calibrate hand-eye`` and ``calibrate table``: the cell's calibration.

Both write a config fragment (``calibration/hand_eye.yaml``, ``calibration/table.yaml``
by default) that ``--config`` reads or that a user pastes into a config.  The sim runs
the whole procedure against the PyBullet cell with a ChArUco board on the table and
reports the error against the simulator's truth; the lab cell's collection is not wired
into the CLI yet, but data collected there (``remp-handeye-data/1``) solve offline with
``--from-dir``.  See calibration/README.md.
"""
from __future__ import annotations

import enum
import math
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from remp_robot.cli.common import EXIT_FAILED, EXIT_OK, emit, fail_input, guard, setup_logging, stderr
from remp_robot.cli.main import app

calibrate_app = typer.Typer(name="calibrate", help="Hand-eye and table calibration of the cell.",
                            no_args_is_help=True)
app.add_typer(calibrate_app, name="calibrate")

DEFAULT_HAND_EYE = Path("calibration/hand_eye.yaml")
DEFAULT_TABLE = Path("calibration/table.yaml")


class Backend(str, enum.Enum):
    sim = "sim"
    ur = "ur"


def _floats(text: str, n: int, what: str) -> list[float]:
    parts = [s for s in text.replace(" ", ",").split(",") if s]
    try:
        vals = [float(s) for s in parts]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        fail_input(f"{what} {text!r}: expected {n} comma-separated numbers")
    return vals


def _board_spec(squares: str, square_m: float, marker_m: float, dictionary: str):
    from remp_robot.calibration.board import BoardSpec

    sq = _floats(squares, 2, "--board-squares")
    if any(v != int(v) for v in sq):
        fail_input(f"--board-squares {squares!r}: expected two whole numbers")
    return BoardSpec((int(sq[0]), int(sq[1])), square_m, marker_m, dictionary)


def _no_ur(what: str) -> None:
    fail_input(f"--backend ur: the lab cell's {what} collection is not wired into the CLI yet (issue 6); "
               "collect a remp-handeye-data/1 folder and solve it with --from-dir")


def _progress(quiet: bool):
    def show(line: str) -> None:
        if not quiet:
            stderr.print(line)

    return show


def _fail(payload: dict, as_json: bool, message: str) -> None:
    import sys

    print(f"remp-robot: calibration failed: {message}", file=sys.stderr)
    emit({**payload, "error": message}, as_json)
    raise typer.Exit(EXIT_FAILED)


_board_opts = dict(
    squares=typer.Option("7,5", "--board-squares", help="ChArUco squares: columns,rows"),
    square_m=typer.Option(0.04, "--board-square-m", min=0.001, help="square side (m)"),
    marker_m=typer.Option(0.03, "--board-marker-m", min=0.001, help="marker side (m)"),
    dictionary=typer.Option("DICT_5X5_100", "--board-dictionary", help="cv2.aruco dictionary name"),
)


def _collect_on_cell(cfg, n_poses: int, spec, board_at: Optional[str], robot_ip: Optional[str], yes: bool, seed: int,
                     progress):
    """Hand-eye views on the lab cell: the board lies on the table where ``board_at``
    says (centred by default); the generated poses look at it from there."""
    from remp_robot.calibration.hand_eye import HandEyeData, collect
    from remp_robot.calibration.poses import calibration_poses
    from remp_robot.calibration.board import centred_board_pose, default_board_pose
    from remp_robot.backends.cell import Table
    from remp_robot.cli.cell import confirm_motion, open_cell
    from remp_robot.loop.signals import interrupt_on_signals, stopped_by

    workspace = Table.from_config(cfg).workspace
    if board_at is None:
        T_board = default_board_pose(spec, workspace)
    else:
        try:
            x, y, yaw = (float(v) for v in board_at.split(","))
        except ValueError:
            fail_input(f"--board-at {board_at!r}: expected X,Y,YAW (metres, radians)")
        T_board = centred_board_pose(spec, x, y, yaw)
    poses = calibration_poses(cfg, spec, T_board, n_poses, seed=seed)
    cell = open_cell("ur", cfg, host=robot_ip)
    try:
        confirm_motion(cell, cfg, f"visit {len(poses)} calibration poses over the board", yes)
        try:
            with interrupt_on_signals():
                views, skipped = collect(cell.robot, cell.camera, cfg, [p for p, _ in poses], progress)
        except KeyboardInterrupt as e:
            cell.robot.stop()
            fail_input(f"stopped by {stopped_by(e)}: the arm was stopped where it was")
    finally:
        cell.disconnect()
    return HandEyeData(spec, cfg.cell.tcp_length_m, views, "ur", None), skipped


@calibrate_app.command("hand-eye")
@guard
def hand_eye_cmd(
    backend: Backend = typer.Option(Backend.sim, "--backend"),
    n_poses: int = typer.Option(12, "--poses", min=3, help="robot poses to visit"),
    out: Path = typer.Option(DEFAULT_HAND_EYE, "--out", help="config fragment to write"),
    save_dir: Optional[Path] = typer.Option(None, "--save-dir", help="keep the frames and poses here"),
    from_dir: Optional[Path] = typer.Option(None, "--from-dir", help="solve a saved data folder (no robot)"),
    squares: str = _board_opts["squares"],
    square_m: float = _board_opts["square_m"],
    marker_m: float = _board_opts["marker_m"],
    dictionary: str = _board_opts["dictionary"],
    seed: Optional[int] = typer.Option(None, "--seed", help="pose generation (default: config seed)"),
    robot_ip: Optional[str] = typer.Option(None, "--robot-ip", help="ur: the robot's address (else ur.host)"),
    board_at: Optional[str] = typer.Option(None, "--board-at", help="ur: X,Y,YAW of the board's centre on the "
                                                                     "table (workspace frame; default: centred)"),
    yes: bool = typer.Option(False, "--yes", help="ur: start without the confirmation prompt"),
    config: Optional[Path] = typer.Option(None, "--config"),
    overrides: List[str] = typer.Option([], "--set"),
    as_json: bool = typer.Option(False, "--json"),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True),
):
    """Hand-eye calibration: where the wrist camera sits on the flange (cell.camera_in_flange).

    The arm visits poses looking at a ChArUco board; every cv2.calibrateHandEye method
    is solved and the one with the smallest AX = XB residual is written."""
    from remp_robot.calibration.hand_eye import (CalibrationFailed, hand_eye_yaml, load_data, pose_error, save_data,
                                                 solve, write_fragment)
    from remp_robot.config import load_config
    from remp_robot.model.transform import pose6_to_T

    setup_logging(verbose)
    cfg = load_config(config, overrides)
    skipped: list[str] = []
    if from_dir is not None:
        if save_dir is not None:
            fail_input("--from-dir and --save-dir: the data are already saved")
        data = load_data(from_dir)
        if not data.views:
            fail_input(f"{from_dir}: the calibration data folder holds no views")
        source = f"data {from_dir}"
    elif backend is Backend.ur:
        data, skipped = _collect_on_cell(cfg, n_poses, _board_spec(squares, square_m, marker_m, dictionary), board_at,
                                         robot_ip, yes, cfg.seed if seed is None else seed, _progress(as_json))
        if save_dir is not None:
            save_data(data, save_dir)
        source = f"lab cell, {len(data.views)} views"
    else:
        from remp_robot.calibration.sim_run import collect_in_sim

        spec = _board_spec(squares, square_m, marker_m, dictionary)
        data, skipped, _ = collect_in_sim(cfg, n_poses, spec, seed=cfg.seed if seed is None else seed,
                                          progress=_progress(as_json))
        if save_dir is not None:
            save_data(data, save_dir)
        source = f"sim, {len(data.views)} views"
    data_dir = from_dir or save_dir
    payload: dict = {"residual": None, "backend": data.backend or backend.value, "views_given": len(data.views),
                     "skipped_poses": skipped, "data_dir": str(data_dir) if data_dir else None}
    truth = (data.sim_truth or {}).get("camera_in_flange_true")
    if truth is not None:
        payload.update(ground_truth_error_m=None, ground_truth_error_rad=None)
    try:
        result = solve(data)
    except CalibrationFailed as e:
        _fail(payload, as_json, str(e))
    b = result.best
    notes = []
    if truth is not None:
        em, er = pose_error(b.T_camera_in_flange, pose6_to_T(np.asarray(truth, dtype=float)))
        payload.update(ground_truth_error_m=em, ground_truth_error_rad=er)
        notes.append(f"sim: {em * 1e3:.3f} mm / {math.degrees(er):.4f} deg from the sim's true mounting "
                     f"(sim.camera_in_flange_true)")
    path = write_fragment(out, hand_eye_yaml(result, source, notes))
    payload.update({
        "residual": b.residual_m, "residual_m": b.residual_m, "residual_rad": b.residual_rad, "method": b.method,
        "camera_in_flange": result.camera_in_flange, "methods": {m: r.to_json() for m, r in result.methods.items()},
        "views_used": len(result.views_used), "views_rejected": result.views_rejected,
        "reprojection_px": result.reprojection_px, "path": str(path),
    })
    human = (f"hand-eye: {b.method}, AX = XB residual {b.residual_m * 1e3:.3f} mm / "
             f"{math.degrees(b.residual_rad):.4f} deg over {len(result.views_used)} views -> {path}")
    if truth is not None:
        human += f"\n  vs the sim's true mounting: {em * 1e3:.3f} mm, {math.degrees(er):.4f} deg"
    emit(payload, as_json, human)
    raise typer.Exit(EXIT_OK)


@calibrate_app.command("table")
@guard
def table_cmd(
    backend: Backend = typer.Option(Backend.sim, "--backend"),
    points: List[str] = typer.Option([], "--point", metavar="X,Y,Z",
                                     help="three taught TCP positions in base (m): the workspace origin, a point "
                                          "on its +x axis, a point at y > 0; no robot is used"),
    board_at: Optional[str] = typer.Option(None, "--board-at", metavar="X,Y,YAW",
                                           help="where the board's origin corner lies in the workspace (m, rad); "
                                                "sim default: the board centred on the table"),
    board_thickness_m: float = typer.Option(0.002, "--board-thickness-m", min=0.0),
    n_poses: int = typer.Option(4, "--poses", min=1, help="views of the board"),
    out: Path = typer.Option(DEFAULT_TABLE, "--out", help="config fragment to write"),
    save_dir: Optional[Path] = typer.Option(None, "--save-dir", help="keep the frames and poses here"),
    from_dir: Optional[Path] = typer.Option(None, "--from-dir", help="use a saved data folder (no robot)"),
    squares: str = _board_opts["squares"],
    square_m: float = _board_opts["square_m"],
    marker_m: float = _board_opts["marker_m"],
    dictionary: str = _board_opts["dictionary"],
    seed: Optional[int] = typer.Option(None, "--seed"),
    config: Optional[Path] = typer.Option(None, "--config"),
    overrides: List[str] = typer.Option([], "--set"),
    as_json: bool = typer.Option(False, "--json"),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True),
):
    """Table calibration: the workspace frame in the base frame (cell.workspace_in_base).

    From three taught points (--point, three times), or from views of the board lying at
    a known place (--board-at), through the configured hand-eye (cell.camera_in_flange)."""
    from remp_robot.calibration.hand_eye import load_data, save_data, write_fragment
    from remp_robot.calibration.board import board_on_table
    from remp_robot.calibration.table import (board_in_base_per_view, table_error, table_yaml, workspace_from_board,
                                              workspace_from_points)
    from remp_robot.config import load_config
    from remp_robot.model.transform import pose6_to_T

    setup_logging(verbose)
    cfg = load_config(config, overrides)
    payload: dict = {"backend": backend.value}
    truth = None
    if points:
        if len(points) != 3:
            fail_input(f"--point: give exactly three (origin, +x, y > 0), got {len(points)}")
        if from_dir is not None or board_at is not None:
            fail_input("--point: the three-point method uses no board (drop --from-dir / --board-at)")
        p0, p1, p2 = (_floats(s, 3, "--point") for s in points)
        result = workspace_from_points(p0, p1, p2)
        source = "three points"
        payload["backend"] = None
    else:
        T_board = None
        if board_at is not None:
            bx, by, byaw = _floats(board_at, 3, "--board-at")
            T_board = board_on_table(bx, by, byaw, board_thickness_m)
        if from_dir is not None:
            if save_dir is not None:
                fail_input("--from-dir and --save-dir: the data are already saved")
            data = load_data(from_dir)
            if not data.views:
                fail_input(f"{from_dir}: the calibration data folder holds no views")
            sim_truth = data.sim_truth or {}
            if T_board is None:
                if "T_board_in_workspace" not in sim_truth:
                    fail_input("--from-dir: give --board-at X,Y,YAW (where the board lay in the workspace)")
                T_board = np.asarray(sim_truth["T_board_in_workspace"], dtype=float)
            truth = sim_truth.get("workspace_in_base")
            source = f"data {from_dir}"
            payload["backend"] = data.backend or None
        elif backend is Backend.ur:
            _no_ur("table")
        else:
            from remp_robot.calibration.sim_run import collect_in_sim

            spec = _board_spec(squares, square_m, marker_m, dictionary)
            data, skipped, T_board = collect_in_sim(cfg, n_poses, spec, T_board_in_workspace=T_board,
                                                    seed=cfg.seed if seed is None else seed,
                                                    progress=_progress(as_json))
            payload["skipped_poses"] = skipped
            if save_dir is not None:
                save_data(data, save_dir)
            truth = data.sim_truth["workspace_in_base"]
            source = "sim, board views"
        if truth is not None:
            payload.update(ground_truth_error_m=None, ground_truth_error_rad=None)
        seen, rejected = board_in_base_per_view(data, pose6_to_T(cfg.cell.camera_in_flange))
        payload["views_rejected"] = rejected
        if not seen:
            _fail({**payload, "workspace_in_base": None}, as_json,
                  f"the board was found in none of the {len(data.views)} views")
        result = workspace_from_board(seen, T_board)
    notes = []
    if truth is not None:
        em, er = table_error(result.workspace_in_base, truth)
        payload.update(ground_truth_error_m=em, ground_truth_error_rad=er)
        notes.append(f"sim: {em * 1e3:.3f} mm / {math.degrees(er):.4f} deg (yaw) from the sim's table")
    path = write_fragment(out, table_yaml(result, source, notes))
    payload.update(result.to_json())
    payload["path"] = str(path)
    x, y, z, yaw = result.workspace_in_base
    human = (f"table ({result.source}): workspace_in_base [{x:.4f}, {y:.4f}, {z:.4f}, {yaw:.4f}], tilt "
             f"{math.degrees(result.tilt_rad):.3f} deg -> {path}")
    if truth is not None:
        human += f"\n  vs the sim's table: {em * 1e3:.3f} mm, {math.degrees(er):.4f} deg"
    emit(payload, as_json, human)
    raise typer.Exit(EXIT_OK)


@calibrate_app.command("board")
@guard
def board_cmd(
    out: Path = typer.Option(..., "--out", help="PNG to write"),
    px_per_square: int = typer.Option(200, "--px-per-square", min=16),
    squares: str = _board_opts["squares"],
    square_m: float = _board_opts["square_m"],
    marker_m: float = _board_opts["marker_m"],
    dictionary: str = _board_opts["dictionary"],
    as_json: bool = typer.Option(False, "--json"),
):
    """Write the calibration board's image, to print at scale (a square = --board-square-m)."""
    from remp_robot.calibration.board import board_image, write_board_png

    spec = _board_spec(squares, square_m, marker_m, dictionary)
    path = write_board_png(spec, out, px_per_square)
    w, h = board_image(spec, px_per_square).size_m
    emit({"path": str(path), "size_m": [w, h], "square_m": spec.square_m}, as_json,
         f"board {spec.squares[0]} x {spec.squares[1]} ({spec.dictionary}) -> {path}: print at "
         f"{w * 1e3:.0f} x {h * 1e3:.0f} mm (squares of {spec.square_m * 1e3:.1f} mm)")
    raise typer.Exit(EXIT_OK)
