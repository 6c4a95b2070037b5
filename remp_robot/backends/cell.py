"""The cell, made by name from the config: the arm inside the safety fence, gripper, camera,
robot model and table.

Every cell (the PyBullet sim, the lab's UR5e, a dry run of either) has the same parts, so
the loop, calibration and the CLI never ask which one they drive: ``robot`` (the arm in a
:class:`~remp_robot.backends.safety.SafeRobot`; ``arm`` unwrapped), ``gripper``, ``camera``,
``model`` (:class:`~remp_robot.model.robot.RobotModel` with the tool), ``table``
(``cell.workspace_size_m`` at ``cell.workspace_in_base``) and ``fence``.

:func:`make_cell` is the one registry (``make_cell("sim", cfg, scene=...)``,
``make_cell("ur", cfg, host=...)``, either with ``dry_run=True``); :func:`register_cell`
adds a backend.  Factories are named by import path: this module imports no backend.
"""
from __future__ import annotations

import importlib
import logging
from dataclasses import dataclass
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from remp_robot.backends.interfaces import BackendError, Camera, Gripper, Robot
from remp_robot.backends.safety import Fence
from remp_robot.config import Config
from remp_robot.errors import InputError
from remp_robot.model.robot import RobotModel
from remp_robot.model.scene import Scene, Workspace
from remp_robot.model.transform import xyzyaw_to_T

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Table:
    """The workspace rectangle (m) and its frame in the robot's base frame (x, y, z, yaw)."""

    width_m: float
    depth_m: float
    workspace_in_base: tuple[float, float, float, float]

    @classmethod
    def from_config(cls, cfg: Config) -> "Table":
        w, d = cfg.cell.workspace_size_m
        return cls(float(w), float(d), tuple(float(v) for v in cfg.cell.workspace_in_base))

    @property
    def workspace(self) -> Workspace:
        return Workspace(self.width_m, self.depth_m)

    @property
    def T_workspace_in_base(self) -> np.ndarray:
        return xyzyaw_to_T(*self.workspace_in_base)

    def check(self, width_m: float, depth_m: float, what: str) -> None:
        """Refuse (:class:`InputError`) a goal photo or case made for another table."""
        if abs(width_m - self.width_m) > 1e-6 or abs(depth_m - self.depth_m) > 1e-6:
            raise InputError(f"{what} is for a {width_m:g} x {depth_m:g} m table, the cell's is {self.width_m:g} x "
                             f"{self.depth_m:g} m (cell.workspace_size_m): nothing moved")


@runtime_checkable
class Cell(Protocol):
    name: str
    dry_run: bool
    robot: Robot
    gripper: Gripper
    camera: Camera
    model: RobotModel
    table: Table
    fence: Fence

    def connect(self) -> "Cell": ...

    def disconnect(self) -> None: ...

    def describe(self) -> str: ...


class TrueWorld(Protocol):
    """The simulator's ground truth (a ``SimWorld``), read only by tests, benchmarks, the
    ``sim`` command's report and the sim's calibration board: its PyBullet ``client``,
    simulated seconds ``time_s`` and every object's true (x, y, yaw) in scene order."""

    client: int
    time_s: float

    def state(self) -> np.ndarray: ...


@runtime_checkable
class SimulatedCell(Cell, Protocol):
    """A :class:`Cell` with a simulated world beside its parts (``None`` until connected)."""

    world: TrueWorld | None


def true_world(cell: Cell) -> TrueWorld:
    """The world of a connected sim ``cell``; :class:`BackendError` for any other cell."""
    if not isinstance(cell, SimulatedCell) or cell.world is None:
        raise BackendError(f"the {cell.name} cell has no simulated world to read the true poses from "
                           "(only a connected sim cell has one)")
    return cell.world


class CellParts:
    """Connects ``robot``, ``gripper``, ``camera`` in that order (closing what opened if
    one fails) and disconnects them in reverse; a context manager."""

    name = "cell"
    dry_run = False
    robot: Robot
    gripper: Gripper
    camera: Camera

    def connect(self):
        opened = []
        try:
            for part in (self.robot, self.gripper, self.camera):
                part.connect()
                opened.append(part)
        except BaseException:
            for part in reversed(opened):
                part.disconnect()
            raise
        return self

    def disconnect(self) -> None:
        for part in (self.camera, self.gripper, self.robot):
            if part.is_connected:
                try:
                    part.disconnect()
                except BackendError as e:  # closing must not hide why we stopped
                    log.warning("disconnecting %s: %s", type(part).__name__, e)

    def describe(self) -> str:
        return self.name

    def __enter__(self):
        return self.connect()

    def __exit__(self, *exc) -> None:
        self.disconnect()


@dataclass(frozen=True)
class CellOptions:
    """What a factory may need: the sim its case (``scene``, objects at ``state``, default
    the start) and a seed, the lab cell the robot's address (``host``, else ``ur.host``)."""

    scene: Scene | None = None
    state: np.ndarray | None = None
    seed: int = 0
    gui: bool = False
    host: str | None = None


CellFactory = Callable[[Config, CellOptions], Any]
_FACTORIES: dict[str, str | CellFactory] = {
    "sim": "remp_robot.backends.sim.cell:make_sim_cell",
    "ur": "remp_robot.backends.ur.cell:make_ur_cell",
}


def register_cell(name: str, factory: str | CellFactory) -> None:
    """Add a backend: ``factory(cfg, options) -> Cell``, or its ``"module:function"`` path."""
    _FACTORIES[name] = factory


def cell_names() -> list[str]:
    return sorted(_FACTORIES)


def _factory(name: str) -> CellFactory:
    if name not in _FACTORIES:
        raise InputError(f"unknown backend {name!r} (valid: {', '.join(cell_names())})")
    f = _FACTORIES[name]
    if isinstance(f, str):
        module, attr = f.split(":")
        f = getattr(importlib.import_module(module), attr)
    return f


def make_cell(name: str, cfg: Config, *, dry_run: bool = False, **options) -> Cell:
    """The cell ``name`` (not connected yet); ``dry_run``: its camera and the arm's state are
    read, every command goes to a recording robot and gripper inside the same fence."""
    cell = _factory(name)(cfg, CellOptions(**options))
    if dry_run:
        from remp_robot.backends.dryrun import DryRunCell

        return DryRunCell(cell)
    return cell
