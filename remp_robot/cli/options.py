"""The options several verbs share, declared once as typer ``Annotated`` aliases.

A verb names an option by its alias and a default (``config: ConfigFile = None``), then
calls :func:`setup` for its logging and config.  Flags (``--json``, ``--yes``) take no
value, and ``--help`` shows none.
"""
from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated, List, Optional

import typer

from remp_robot.cli.common import setup_logging
from remp_robot.config import CELL_ENV, CELLS_DIR_DEFAULT, CELLS_DIR_ENV, Config, LoadedConfig, compose


class Backend(str, enum.Enum):
    sim = "sim"
    ur = "ur"


class State(str, enum.Enum):
    start = "start"
    goal = "goal"


ConfigFile = Annotated[Optional[List[Path]], typer.Option(
    "--config", metavar="YAML", help="YAML config file (repeatable: merged in order, key by key, over the defaults "
                                     "and the cell profile; `remp-robot config show` prints the result)")]
Overrides = Annotated[List[str], typer.Option("--set", metavar="KEY=VALUE",
                                              help="override one config key, section.key=value (repeatable; "
                                                   "after every --config file)")]
CellName = Annotated[Optional[str], typer.Option(
    "--cell", metavar="NAME", envvar=CELL_ENV, show_envvar=True,
    help=f"cell profile: the folder {CELLS_DIR_DEFAULT}/NAME/ (or under ${CELLS_DIR_ENV}) with the cell's "
         "settings and calibrations, merged before --config and --set")]
Json = Annotated[bool, typer.Option("--json", help="print one JSON object on stdout")]
Verbose = Annotated[int, typer.Option("--verbose", "-v", count=True, metavar="",
                                      help="more logging on stderr: -v info, -vv debug (counted)")]
Seed = Annotated[Optional[int], typer.Option("--seed", help="random seed (default: the config's seed)")]
Workers = Annotated[Optional[int], typer.Option("--workers", "-j", min=0,
                                                help="planner worker processes; 0 = every core "
                                                     "(default: planning.workers)")]
Budget = Annotated[Optional[float], typer.Option("--budget", min=0.001,
                                                 help="planner seconds per decision (default: planning.budget_s)")]
Planner = Annotated[Optional[str], typer.Option("--planner", "-p", help="hbfs or pmmr")]
Segmenter = Annotated[Optional[str], typer.Option("--segmenter",
                                                  help="depth or sam (default: perception.segmenter)")]
BackendOpt = Annotated[Backend, typer.Option("--backend", help="sim (the PyBullet cell) or ur (the lab cell)")]
Scene = Annotated[Optional[Path], typer.Option("--scene", help="sim: the case that sets the table")]
RobotIp = Annotated[Optional[str], typer.Option("--robot-ip", help="ur: the robot's address (else ur.host)")]
Yes = Annotated[bool, typer.Option("--yes", help="ur: start moving without the confirmation prompt")]
SaveDir = Annotated[Optional[Path], typer.Option("--save-dir", help="keep the frames and poses here")]
FromDir = Annotated[Optional[Path], typer.Option("--from-dir", help="use a saved data folder (no robot)")]
Session = Annotated[Path, typer.Argument(metavar="SESSION", help="a session folder (or its session.mcap)")]


def setup(verbose: int, config, overrides: List[str], *flags: str, cell: Optional[str] = None) -> Config:
    """Logging at ``-v`` and the config: the defaults, the cell profile, each ``--config``
    file, ``--set`` and then the verb's own option flags (``section.key=value``)."""
    return setup_loaded(verbose, config, overrides, *flags, cell=cell).config


def setup_loaded(verbose: int, config, overrides: List[str], *flags: str,
                 cell: Optional[str] = None) -> LoadedConfig:
    """As :func:`setup`, with the layer each key came from and the cell profile."""
    setup_logging(verbose)
    return compose(config or (), [*(overrides or ()), *flags], cell=cell or None)
