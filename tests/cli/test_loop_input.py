"""``run`` and ``demo``: bad input is exit 2 with one line, no traceback: a planner name
that is none of the registered ones (found before a cell is opened or a goal photo read),
a session folder that cannot be made."""
from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import DATA


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "remp_robot.cli.main", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args", [
    ["run", "--goal", "/nonexistent/goal.png", "--scene", str(DATA / "scene-5.1.json"), "--planner", "bogus",
     "--no-record"],
    ["demo", "--set", "loop.planner=bogus", "--no-record", "--json"],
])
def test_an_unknown_planner_is_exit_2_with_one_line(args):
    r = _run(*args)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("remp-robot: error:")]
    assert len(lines) == 1 and "unknown planner 'bogus'" in lines[0]


def test_a_session_folder_that_cannot_be_made_is_exit_2_with_one_line(tmp_path):
    pytest.importorskip("pybullet")
    goal = tmp_path / "goal.png"
    r = _run("capture", "--scene", str(DATA / "scene-5.1.json"), "--state", "goal", "--out", str(goal))
    assert r.returncode == 0, r.stderr
    r = _run("run", "--goal", str(goal), "--scene", str(DATA / "scene-5.1.json"), "--record", "/proc/remp-x/s",
             "--json")
    assert r.returncode == 2, r.stderr[-2000:]
    assert "Traceback" not in r.stderr and r.stdout == ""
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("remp-robot: error:")]
    assert len(lines) == 1 and "/proc/remp-x/s" in lines[0]
