"""Shared fixtures: small crafted scenes (tests never read ../shared)."""
from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest

from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace

DATA = Path(__file__).parent / "data"

# Tests send SIGINT to the commands they start and expect Ctrl-C's behaviour.  A pytest
# started in the background of a non-interactive shell (`./.ci/run &`, nohup) inherits
# SIGINT ignored, and so would every command it starts (an ignored signal stays ignored
# across exec; Python then installs no KeyboardInterrupt handler).  A handler set here is
# reset to the default at each exec, so the commands get the disposition a terminal gives.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


# The whole-run tests move the arm at the fence's speed caps (travel 0.5 m/s, joints 1.5
# rad/s) and approach at twice the default; pushes keep theirs.  The commands, checks and
# faults are the same; a run simulates (and the emulator plays out in real time) about a
# third less motion.
FAST_MOTION = ["robot_time.speed_m_s=0.5", "robot_time.accel_m_s2=2.0", "robot_time.approach_speed_m_s=0.2",
               "cell.survey_joint_speed_rad_s=1.5"]


def as_sets(items: list[str]) -> list[str]:
    """``--set`` options for each ``key=value`` of ``items``."""
    return [a for s in items for a in ("--set", s)]


def rect(w: float, h: float) -> np.ndarray:
    return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])


def obj(oid: str, poly, start, goal, primitive: str = "pick_place", height: float = 0.05) -> ObjectSpec:
    return ObjectSpec(oid, np.asarray(poly, float), height, Primitive(primitive),
                      np.asarray(start, float), np.asarray(goal, float))


def make_scene(*objects: ObjectSpec, name: str = "t", width: float = 0.78, depth: float = 0.52) -> Scene:
    return Scene(name, Workspace(width, depth), tuple(objects))


@pytest.fixture
def swap_scene() -> Scene:
    """Two boxes that must swap places: a 2-cycle (needs a third action)."""
    return make_scene(
        obj("a", rect(0.10, 0.08), [0.25, 0.26, 0.0], [0.45, 0.26, 0.0]),
        obj("b", rect(0.10, 0.08), [0.45, 0.26, 0.0], [0.25, 0.26, 0.0]),
    )


@pytest.fixture
def wall_scene() -> Scene:
    """A push object that must go around a long wall to reach its goal."""
    return make_scene(
        obj("box", rect(0.08, 0.08), [0.12, 0.15, 0.0], [0.66, 0.15, 0.0], "push"),
        obj("wall", rect(0.04, 0.40), [0.39, 0.20, 0.0], [0.39, 0.20, 0.0], "push"),
    )


# --- running the suite in parallel (pytest-xdist, `-n` in pyproject.toml) -------------------
# Tests that share a module-scoped fixture (a recorded session, a Ray head, an emulator) go to
# one worker together, so the fixture is built once (`--dist loadgroup`).  The slow real-time
# tests (marked `slow`) are handed out first, so that none of them starts last and holds the
# run up alone while the other workers sit idle.

def _shares_module_fixture(item: pytest.Item) -> bool:
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(d.scope in ("module", "package") for defs in info.name2fixturedefs.values() for d in defs)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if _shares_module_fixture(item) and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__ if item.module else item.nodeid))
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)   # stable: the slow first
