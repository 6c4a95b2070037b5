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


def confirm_motion(cell, cfg: Config, what: str, yes: bool, about: list[str] | tuple[str, ...] = ()) -> None:
    """A summary of what is about to move (with ``about``: the profile and calibrations),
    and a yes from the operator (or ``--yes``)."""
    state = cell.robot.state()
    rt = cfg.robot_time
    for line in about:
        stderr.print(line, markup=False, highlight=False, soft_wrap=True)
    stderr.print(f"About to {what} with {cell.describe()} (mode {state.mode}).\n"
                 f"  {cell.fence.describe()}; speeds travel {rt.speed_m_s} m/s, drag {rt.push_speed_m_s} m/s\n"
                 f"  Ctrl-C stops the arm at once; the vacuum is kept on.", soft_wrap=True)
    if yes:
        return
    if not sys.stdin.isatty():
        fail_input("refusing to move a real arm without confirmation: run in a terminal, or pass --yes")
    if not typer.confirm("Start moving the arm?", default=False):
        fail_input("not confirmed: nothing moved")


def profile_lines(loaded) -> list[str]:
    """What the run's settings come from: the cell profile and its calibrations' dates
    and figures (or a warning that the cell is uncalibrated)."""
    from remp_robot.config import CALIBRATION_KEYS

    lines = []
    if loaded.cell is not None:
        lines.append(f"cell profile {loaded.cell.name} ({loaded.cell.dir}/)")
    cals = loaded.calibrations()
    for kind, key in CALIBRATION_KEYS.items():
        if kind in cals:
            c = cals[kind]
            lines.append(f"  {kind} calibration {c.get('date', 'undated')}: {c.get('quality', 'no figures')}")
        else:
            src = loaded.sources.get(key, "default")
            lines.append(f"  {kind} calibration: {key} from {src}"
                         + (" (the sim cell's value: calibrate this cell first)" if src == "default" else ""))
    return lines
