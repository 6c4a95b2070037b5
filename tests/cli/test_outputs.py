"""Every command: an output that cannot be written is bad input (one line, exit 2), checked
before the work where the path is known up front."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import DATA

SCENE = str(DATA / "scene-5.1.json")
SAMPLE = str(Path(__file__).resolve().parents[2] / "recordings" / "sample-4.1")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "remp_robot.cli.main", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args", [
    ["plan", SCENE, "--planner", "hbfs", "--seed", "1", "-o", "/proc/remp-x/p.json"],
    ["plan", SCENE, "--planner", "hbfs", "--seed", "1", "--draw", "/proc/remp-x/d.png"],
    ["generate", "--objects", "3..3", "--per-size", "1", "--seed", "1", "--out", "/proc/remp-x"],
    ["report", SAMPLE, "--out", "/proc/remp-x/report"],
    ["calibrate", "board", "--out", "/proc/remp-x/board.png"],
    ["calibrate", "hand-eye", "--out", "/proc/remp-x/he.yaml"],  # refused before the sim cell is made
    ["calibrate", "table", "--save-dir", "/proc/remp-x/data", "--out", "/tmp/remp-unused.yaml"],
    ["capture", "--scene", SCENE, "--out", "/proc/remp-x/goal.png"],  # refused before the sim cell is made
    ["capture", "--scene", SCENE, "--out", "/tmp/remp-unused.png", "--frame", "/proc/remp-x/frame"],
    ["sim", SCENE, "--plan", str(DATA / "plan-5.1.json"), "--report", "/proc/remp-x/r.json"],  # before the run
    ["bench", SCENE, "--planner", "hbfs", "--trials", "1", "--out", "/proc/remp-x/bench"],  # before any run
])
def test_unwritable_output_is_exit_2_with_one_line(args):
    r = _run(*args)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("remp-robot: error:")]
    assert len(lines) == 1 and "/proc/remp-x" in lines[0]
    assert "Traceback" not in r.stderr
