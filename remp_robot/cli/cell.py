"""Opening the lab cell from a verb: connection errors as one line, and the operator's
confirmation before the first motion of a real arm."""
from __future__ import annotations

import sys

import typer

from remp_robot.cli.common import fail_input, stderr
from remp_robot.config import Config
from remp_robot.model.scene import Workspace


def open_ur_cell(cfg: Config, workspace: Workspace, robot_ip: str | None):
    """A connected :class:`~remp_robot.backends.ur.cell.URCell`; exit 2 with the driver's
    message when a part cannot be reached."""
    from remp_robot.backends.interfaces import BackendError
    from remp_robot.backends.ur.cell import URCell

    cell = URCell(cfg, workspace, robot_ip)
    try:
        return cell.connect()
    except BackendError as e:
        fail_input(str(e))


def confirm_motion(cell, cfg: Config, what: str, yes: bool) -> None:
    """A summary of what is about to move, and a yes from the operator (or ``--yes``)."""
    state = cell.robot.state()
    f, rt = cell.fence, cfg.robot_time
    stderr.print(f"About to {what} with the arm at {cell.host} (mode {state.mode}).\n"
                 f"  TCP fence (workspace frame) {f.lo} .. {f.hi} m; speeds travel {rt.speed_m_s} m/s, "
                 f"drag {rt.push_speed_m_s} m/s (caps {cfg.fence.max_linear_speed_m_s} m/s)\n"
                 f"  Ctrl-C stops the arm at once; the vacuum is kept on.")
    if yes:
        return
    if not sys.stdin.isatty():
        fail_input("refusing to move a real arm without confirmation: run in a terminal, or pass --yes")
    if not typer.confirm("Start moving the arm?", default=False):
        fail_input("not confirmed: nothing moved")
