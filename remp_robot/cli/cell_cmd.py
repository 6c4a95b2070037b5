"""``remp-robot cell check``: a picture of the table, the fence and the workspace axes
drawn into the live camera view through the cell's calibration (``calibration/check.py``)."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from remp_robot.cli.common import Typer, fail_input, finish, stderr
from remp_robot.cli.main import app
from remp_robot.cli.options import (Backend, BackendOpt, CellName, ConfigFile, Json, Overrides, RobotIp, Seed,
                                    Verbose, Yes, setup_loaded)

cell_app = Typer(name="cell", help="The cell itself: check its calibration with a picture.", no_args_is_help=True)
app.add_typer(cell_app, name="cell")


def _sim_cell(cfg, spec, T_board, seed: int):
    """The sim cell's empty table with the board on it (``spec`` None: no board)."""
    from remp_robot.backends.cell import make_cell
    from remp_robot.calibration.board import default_board_pose
    from remp_robot.calibration.collect import empty_scene
    from remp_robot.calibration.sim_board import add_board

    scene = empty_scene(cfg)
    cell = make_cell("sim", cfg, scene=scene, seed=seed).connect()
    if spec is not None:
        add_board(cell.world, spec, default_board_pose(spec, scene.workspace) if T_board is None else T_board)
    return cell


@cell_app.command("check")
def check(
    cell: CellName = None,
    backend: BackendOpt = Backend.ur,
    out: Optional[Path] = typer.Option(None, "--out", help="PNG to write (default: check.png in the cell profile, "
                                                           "else ./cell-check.png)"),
    board_at: Optional[str] = typer.Option(None, "--board-at", metavar="X,Y,YAW",
                                           help="where the board's origin corner lies in the workspace (m, rad): "
                                                "the error is then measured against it (default: against the "
                                                "table plane where the board is seen)"),
    no_board: bool = typer.Option(False, "--no-board", help="draw only; sim: no board on the table"),
    squares: str = typer.Option("7,5", "--board-squares", help="ChArUco squares: columns,rows"),
    square_m: float = typer.Option(0.04, "--board-square-m", min=0.001, help="square side (m)"),
    marker_m: float = typer.Option(0.03, "--board-marker-m", min=0.001, help="marker side (m)"),
    dictionary: str = typer.Option("DICT_5X5_100", "--board-dictionary", help="cv2.aruco dictionary name"),
    robot_ip: RobotIp = None,
    yes: Yes = False,
    seed: Seed = None,
    config: ConfigFile = None,
    overrides: Overrides = [],
    as_json: Json = False,
    verbose: Verbose = 0,
):
    """Move the camera to the survey pose (ur: after confirmation), grab a frame and write
    it with the table outline, the fence box and the workspace axes drawn in through the
    calibration; a ChArUco board on the table gives the error in px and mm."""
    from remp_robot.calibration.board import board_on_table
    from remp_robot.calibration.check import check_frame, write_png
    from remp_robot.cli.calibrate_cmd import _board_spec, _floats
    from remp_robot.cli.cell import confirm_motion, open_cell, profile_lines
    from remp_robot.execution.survey import go_to_survey, grab_frame
    from remp_robot.loop.signals import interrupt_on_signals, stopped_by
    from remp_robot.model.files import ensure_file_target

    loaded = setup_loaded(verbose, config, overrides, cell=cell)
    cfg = loaded.config
    path = out or (loaded.cell.dir / "check.png" if loaded.cell else Path("cell-check.png"))
    ensure_file_target(path)
    spec = None if no_board else _board_spec(squares, square_m, marker_m, dictionary)
    T_board = board_on_table(*_floats(board_at, 3, "--board-at")) if board_at else None
    if backend is Backend.ur:
        the_cell = open_cell("ur", cfg, host=robot_ip)
        try:
            confirm_motion(the_cell, cfg, "move the camera to the survey pose for a check picture", yes,
                           profile_lines(loaded))
        except BaseException:
            the_cell.disconnect()
            raise
    else:
        for line in profile_lines(loaded):
            stderr.print(line, markup=False, highlight=False, soft_wrap=True)
        the_cell = _sim_cell(cfg, spec, T_board, cfg.seed if seed is None else seed)
    try:
        with interrupt_on_signals():
            res = go_to_survey(the_cell.robot, cfg, the_cell.table.workspace)
            if not res.ok:
                from remp_robot.cli.stops import error_notice

                fail_input(error_notice(f"survey move: {res.status.value}: {res.message}", None).text()
                           .replace("start the run again (it was not recorded, so it cannot be resumed)",
                                    "check the cell again"))
            frame = grab_frame(the_cell.camera, the_cell.robot, cfg)
    except KeyboardInterrupt as e:
        the_cell.robot.stop()
        fail_input(f"stopped by {stopped_by(e)}: the arm was stopped where it was; nothing was written")
    finally:
        the_cell.disconnect()
    table = the_cell.table
    result = check_frame(frame, table.width_m, table.depth_m, the_cell.fence, table.T_workspace_in_base, spec,
                         T_board)
    write_png(result.image, path)
    payload = {"path": str(path), **result.to_json(), "cell": loaded.cell.name if loaded.cell else None,
               "backend": backend.value, "calibrations": loaded.calibrations()}
    human = f"cell check -> {path}"
    if result.reprojection_px is not None:
        human += (f"\n  {result.board}: the calibration misses the corners found by {result.reprojection_px:.2f} px, "
                  f"{result.error_mm:.1f} mm (RMS)")
    elif result.board:
        human += f"\n  {result.board}: only the drawing; put the board on the table for figures"
    human += "\n  look: the yellow outline should lie on the table's edges, the axes at its origin corner"
    finish(payload, as_json, human)
