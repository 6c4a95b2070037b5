"""Opening a cell from a verb: connection errors as one line, and the operator's
confirmation before the first motion of a real arm."""
from __future__ import annotations

import sys

import typer

from remp_robot.cli.common import fail_input, stderr
from remp_robot.config import Config


def open_cell(backend: str, cfg: Config, *, dry_run: bool = False, **options):
    """A connected cell from the registry; exit 2 with the driver's message when a part
    cannot be reached (the parts opened before it are closed)."""
    from remp_robot.backends.cell import make_cell
    from remp_robot.backends.interfaces import BackendError

    cell = make_cell(backend, cfg, dry_run=dry_run, **options)
    try:
        return cell.connect()
    except BackendError as e:
        fail_input(str(e))


def confirm_motion(cell, cfg: Config, what: str, yes: bool) -> None:
    """A summary of what is about to move, and a yes from the operator (or ``--yes``)."""
    state = cell.robot.state()
    rt = cfg.robot_time
    stderr.print(f"About to {what} with {cell.describe()} (mode {state.mode}).\n"
                 f"  {cell.fence.describe()}; speeds travel {rt.speed_m_s} m/s, drag {rt.push_speed_m_s} m/s\n"
                 f"  Ctrl-C stops the arm at once; the vacuum is kept on.")
    if yes:
        return
    if not sys.stdin.isatty():
        fail_input("refusing to move a real arm without confirmation: run in a terminal, or pass --yes")
    if not typer.confirm("Start moving the arm?", default=False):
        fail_input("not confirmed: nothing moved")
