"""The options several verbs share, declared once as typer ``Annotated`` aliases.

A verb names an option by its alias and a default (``config: ConfigFile = None``), then
calls :func:`setup` for its logging and config.  Flags (``--json``, ``--yes``) take no
value, and ``--help`` shows none.
"""
from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated, List, Optional, get_args

import typer

from remp_robot.cli.common import setup_logging
from remp_robot.config import CELL_ENV, CELLS_DIR_DEFAULT, CELLS_DIR_ENV, Config, LoadedConfig, LoopConfig, compose

# The registered planners and segmenters (planning.api, perception.segment: importing them
# here would slow every command's start); a verb still checks the registry.
PLANNERS = ("hbfs", "pmmr")
SEGMENTERS = ("depth", "sam")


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
# Choices shown in --help.  A verb receives the StrEnum member, which is its name as a str.
PlannerName = enum.StrEnum("PlannerName", {n: n for n in PLANNERS})
SegmenterName = enum.StrEnum("SegmenterName", {n: n for n in SEGMENTERS})
PushRuleName = enum.StrEnum("PushRuleName", {n: n for n in get_args(LoopConfig.model_fields["push_rule"].annotation)})
Planner = Annotated[Optional[PlannerName], typer.Option("--planner", "-p", help="the planner (default: loop.planner)")]
Segmenter = Annotated[Optional[SegmenterName], typer.Option("--segmenter",
                                                            help="default: perception.segmenter")]
PushRule = Annotated[Optional[PushRuleName], typer.Option(
    "--push-rule", help="which objects are pushed: as the case file says (scene), by footprint (size), by height, "
                        "none or all (default: loop.push_rule, e.g. from the cell profile)")]
BackendOpt = Annotated[Backend, typer.Option("--backend", help="sim (the PyBullet cell) or ur (the lab cell)")]
Scene = Annotated[Optional[Path], typer.Option("--scene", help="sim: the case that sets the table")]
RobotIp = Annotated[Optional[str], typer.Option("--robot-ip", help="ur: the robot's address (else ur.host)")]
Yes = Annotated[bool, typer.Option("--yes", help="ur: start moving without the confirmation prompt")]
SaveDir = Annotated[Optional[Path], typer.Option("--save-dir", help="keep the frames and poses here")]
FromDir = Annotated[Optional[Path], typer.Option("--from-dir", help="use a saved data folder (no robot)")]
Live = Annotated[Optional[str], typer.Option(
    "--live", metavar="[HOST:PORT]", help="serve a Foxglove live view (WebSocket) while the command runs; alone: "
                                          "127.0.0.1:8765 (loopback); another host is your explicit choice")]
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
