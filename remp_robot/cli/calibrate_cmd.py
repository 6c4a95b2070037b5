"""``remp-robot calibrate hand-eye``, ``calibrate table`` and ``calibrate board``.

Hand-eye and table write a config fragment: into the cell profile with ``--cell NAME``
(``cells/NAME/hand_eye.yaml``, ``table.yaml``; the result replaced is kept under
``cells/NAME/history/`` with its date and figures), else to ``--out``
(``calibration/hand_eye.yaml``, ``calibration/table.yaml`` by default), a file
``--config`` reads.  The views of the board
come from the lab cell (``--backend ur``, after the operator's confirmation), the sim
cell with a ChArUco board on its table (``--backend sim``, also reporting the error
against the simulator's truth) or a saved data folder (``--from-dir``); the procedure is
``remp_robot.calibration.collect``'s.  See calibration/README.md.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated, List, NoReturn, Optional

import numpy as np
import typer

from remp_robot.cli.common import Typer, fail_input, finish, stderr
from remp_robot.cli.main import app
from remp_robot.cli.options import (Backend, BackendOpt, CellName, ConfigFile, FromDir, Json, Overrides, RobotIp,
                                    SaveDir, Seed, Verbose, Yes, setup)
from remp_robot.config import Config

calibrate_app = Typer(name="calibrate", help="Hand-eye and table calibration of the cell.",
                            no_args_is_help=True)
app.add_typer(calibrate_app, name="calibrate")

Squares = Annotated[str, typer.Option("--board-squares", help="ChArUco squares: columns,rows")]
SquareM = Annotated[float, typer.Option("--board-square-m", min=0.001, help="square side (m)")]
MarkerM = Annotated[float, typer.Option("--board-marker-m", min=0.001, help="marker side (m)")]
Dictionary = Annotated[str, typer.Option("--board-dictionary", help="cv2.aruco dictionary name")]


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


def _views(backend: Backend, cfg: Config, spec, T_board, n_poses: int, robot_ip, yes: bool, seed: Optional[int],
           save_dir: Optional[Path], quiet: bool):
    """The views of the board from the backend (saved to ``save_dir`` when given), the
    skipped poses and the board's pose in the workspace.  On the lab cell: after the
    operator's confirmation; Ctrl-C, SIGTERM or SIGHUP stop the arm (exit 2: nothing was
    calibrated)."""
    from remp_robot.backends.cell import Table
    from remp_robot.calibration.board import default_board_pose
    from remp_robot.calibration.collect import collect_in_sim, collect_on_cell
    from remp_robot.calibration.hand_eye import save_data
    from remp_robot.cli.cell import confirm_motion, open_cell
    from remp_robot.loop.signals import interrupt_on_signals, stopped_by

    seed, progress = cfg.seed if seed is None else seed, None if quiet else stderr.print
    if backend is Backend.ur:
        if T_board is None:
            T_board = default_board_pose(spec, Table.from_config(cfg).workspace)
        cell = open_cell("ur", cfg, host=robot_ip)
        try:
            with interrupt_on_signals():
                data, skipped = collect_on_cell(cell, cfg, spec, T_board, n_poses, seed, progress,
                                                before_motion=lambda n: confirm_motion(
                                                    cell, cfg, f"visit {n} calibration poses over the board", yes))
        except KeyboardInterrupt as e:
            fail_input(f"stopped by {stopped_by(e)}: the arm was stopped where it was")
        finally:
            cell.disconnect()
    else:
        data, skipped, T_board = collect_in_sim(cfg, n_poses, spec, T_board, seed=seed, progress=progress)
    if save_dir is not None:
        save_data(data, save_dir)
    return data, skipped, T_board


def _outputs(out: Optional[Path], default: str, cell: Optional[str], save_dir: Optional[Path],
             from_dir: Optional[Path]):
    """Where the result goes (a file, or the cell profile), refused before any robot
    moves when it cannot be written (exit 2); and ``--save-dir`` with ``--from-dir``
    refused before either folder is made."""
    from remp_robot.config import cell_profile
    from remp_robot.model.files import ensure_dir, ensure_file_target

    if from_dir is not None and save_dir is not None:
        fail_input("--from-dir and --save-dir: the data are already saved")
    if cell and out is not None:
        fail_input(f"--cell {cell} and --out {out}: the result goes into the cell profile; give one")
    if cell:
        target = cell_profile(cell, must_exist=False)
        ensure_dir(target.dir)
    else:
        target = ensure_file_target(out or Path(default))
    if save_dir is not None:
        ensure_dir(save_dir)
    return target


def _cfg(verbose, cell: Optional[str], config, overrides):
    """The config, with the profile when it exists (a first calibration makes it)."""
    from remp_robot.config import cell_profile

    return setup(verbose, config, overrides, cell=cell if cell and cell_profile(cell, must_exist=False).exists()
                 else None)


def _saved(from_dir: Path):
    from remp_robot.calibration.hand_eye import load_data

    data = load_data(from_dir)
    if not data.views:
        fail_input(f"{from_dir}: the calibration data folder holds no views")
    return data


def _emit(run, as_json: bool) -> NoReturn:
    if run.error is not None:
        print(f"remp-robot: calibration failed: {run.error}", file=sys.stderr)
    finish(run.payload, as_json, None if run.error is not None else run.text(), run.error is None)


@calibrate_app.command("hand-eye")
def hand_eye_cmd(
    backend: BackendOpt = Backend.sim,
    n_poses: int = typer.Option(12, "--poses", min=3, help="robot poses to visit"),
    out: Optional[Path] = typer.Option(None, "--out", help="config fragment to write (default: into the --cell "
                                                           "profile, else calibration/hand_eye.yaml)"),
    save_dir: SaveDir = None,
    from_dir: FromDir = None,
    squares: Squares = "7,5",
    square_m: SquareM = 0.04,
    marker_m: MarkerM = 0.03,
    dictionary: Dictionary = "DICT_5X5_100",
    seed: Seed = None,
    robot_ip: RobotIp = None,
    board_at: Optional[str] = typer.Option(None, "--board-at", help="ur: X,Y,YAW of the board's centre on the "
                                                                     "table (workspace frame; default: centred)"),
    yes: Yes = False,
    cell: CellName = None,
    config: ConfigFile = None,
    overrides: Overrides = [],
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Hand-eye calibration: where the wrist camera sits on the flange (cell.camera_in_flange).

    The arm visits poses looking at a ChArUco board; every cv2.calibrateHandEye method
    is solved and the one with the smallest AX = XB residual is written."""
    from remp_robot.calibration.board import centred_board_pose
    from remp_robot.calibration.collect import hand_eye_run

    cfg = _cfg(verbose, cell, config, overrides)
    out = _outputs(out, "calibration/hand_eye.yaml", cell, save_dir, from_dir)
    skipped: list[str] = []
    if from_dir is not None:
        data, source = _saved(from_dir), f"data {from_dir}"
    else:
        spec = _board_spec(squares, square_m, marker_m, dictionary)
        T_board = None  # the sim's board lies centred; on the lab cell where --board-at says
        if backend is Backend.ur and board_at is not None:
            T_board = centred_board_pose(spec, *_floats(board_at, 3, "--board-at"))
        data, skipped, _ = _views(backend, cfg, spec, T_board, n_poses, robot_ip, yes, seed, save_dir, as_json)
        source = f"{'lab cell' if backend is Backend.ur else 'sim'}, {len(data.views)} views"
    _emit(hand_eye_run(data, out, source, skipped, from_dir or save_dir, backend.value), as_json)


@calibrate_app.command("table")
def table_cmd(
    backend: BackendOpt = Backend.sim,
    points: List[str] = typer.Option([], "--point", metavar="X,Y,Z",
                                     help="three taught TCP positions in base (m): the workspace origin, a point "
                                          "on its +x axis, a point at y > 0; no robot is used"),
    board_at: Optional[str] = typer.Option(None, "--board-at", metavar="X,Y,YAW",
                                           help="where the board's origin corner lies in the workspace (m, rad); "
                                                "sim default: the board centred on the table; ur: needed"),
    board_thickness_m: float = typer.Option(0.002, "--board-thickness-m", min=0.0),
    n_poses: int = typer.Option(4, "--poses", min=1, help="views of the board"),
    out: Optional[Path] = typer.Option(None, "--out", help="config fragment to write (default: into the --cell "
                                                           "profile, else calibration/table.yaml)"),
    save_dir: SaveDir = None,
    from_dir: FromDir = None,
    squares: Squares = "7,5",
    square_m: SquareM = 0.04,
    marker_m: MarkerM = 0.03,
    dictionary: Dictionary = "DICT_5X5_100",
    seed: Seed = None,
    robot_ip: RobotIp = None,
    yes: Yes = False,
    cell: CellName = None,
    config: ConfigFile = None,
    overrides: Overrides = [],
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Table calibration: the workspace frame in the base frame (cell.workspace_in_base).

    From three taught points (--point, three times), or from views of the board lying at
    a known place (--board-at), through the configured hand-eye (cell.camera_in_flange)."""
    from remp_robot.calibration.board import board_on_table
    from remp_robot.calibration.collect import table_run_from_board, table_run_from_points

    cfg = _cfg(verbose, cell, config, overrides)
    out = _outputs(out, "calibration/table.yaml", cell, save_dir, from_dir)
    if points:
        if len(points) != 3:
            fail_input(f"--point: give exactly three (origin, +x, y > 0), got {len(points)}")
        if from_dir is not None or board_at is not None:
            fail_input("--point: the three-point method uses no board (drop --from-dir / --board-at)")
        _emit(table_run_from_points([_floats(s, 3, "--point") for s in points], out), as_json)
    T_board = None
    if board_at is not None:
        T_board = board_on_table(*_floats(board_at, 3, "--board-at"), board_thickness_m)
    payload: dict = {"backend": backend.value}
    if from_dir is not None:
        data = _saved(from_dir)
        if T_board is None:
            if "T_board_in_workspace" not in (data.sim_truth or {}):
                fail_input("--from-dir: give --board-at X,Y,YAW (where the board lay in the workspace)")
            T_board = np.asarray(data.sim_truth["T_board_in_workspace"], dtype=float)
        source, payload["backend"] = f"data {from_dir}", data.backend or None
    else:
        if backend is Backend.ur and T_board is None:
            fail_input("--backend ur: give --board-at X,Y,YAW (where the board's origin corner lies on the table)")
        spec = _board_spec(squares, square_m, marker_m, dictionary)
        data, payload["skipped_poses"], T_board = _views(backend, cfg, spec, T_board, n_poses, robot_ip, yes, seed,
                                                         save_dir, as_json)
        source = f"{'lab cell' if backend is Backend.ur else 'sim'}, board views"
    _emit(table_run_from_board(data, T_board, cfg, out, source, payload), as_json)


@calibrate_app.command("board")
def board_cmd(
    out: Path = typer.Option(..., "--out", help="PNG to write"),
    px_per_square: int = typer.Option(200, "--px-per-square", min=16),
    squares: Squares = "7,5",
    square_m: SquareM = 0.04,
    marker_m: MarkerM = 0.03,
    dictionary: Dictionary = "DICT_5X5_100",
    as_json: Json = False,
):
    """Write the calibration board's image, to print at scale (a square = --board-square-m)."""
    from remp_robot.calibration.board import board_image, write_board_png

    spec = _board_spec(squares, square_m, marker_m, dictionary)
    path = write_board_png(spec, out, px_per_square)
    w, h = board_image(spec, px_per_square).size_m
    finish({"path": str(path), "size_m": [w, h], "square_m": spec.square_m}, as_json,
           f"board {spec.squares[0]} x {spec.squares[1]} ({spec.dictionary}) -> {path}: print at "
           f"{w * 1e3:.0f} x {h * 1e3:.0f} mm (squares of {spec.square_m * 1e3:.1f} mm)")
