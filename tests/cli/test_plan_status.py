"""``plan``'s live status line: on a terminal only, fed by the planners' whole plans."""
from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
import time

import pytest

from remp_robot.config import Config
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.planning.api import PlanOptions, plan_scene
from tests.conftest import DATA

CASE = DATA / "paper40-4.1.json"
PLAN = [sys.executable, "-m", "remp_robot", "plan", str(CASE), "--workers", "1", "--seed", "0"]


@pytest.mark.parametrize("planner", ["hbfs", "pmmr"])
def test_the_planners_tell_each_whole_plan_they_find(planner):
    found: list[int] = []
    plan = plan_scene(load_scene(CASE), planner, Config(), PlanOptions(seed=0, workers=1, on_plan=found.append))
    assert plan.solved and found
    assert min(found) >= plan.n_actions  # the final plan is the best told (or shorter after merging)


def _run_in_terminal(cmd: list[str], timeout_s: float = 240.0) -> tuple[int, str]:
    """Run ``cmd`` with stdout and stderr on a pseudo-terminal; its exit code and all it wrote."""
    leader, follower = pty.openpty()
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=follower, stderr=follower, close_fds=True,
                            env={**os.environ, "COLUMNS": "200", "TERM": "xterm"})
    os.close(follower)
    out, deadline = b"", time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            ready, _, _ = select.select([leader], [], [], 0.5)
            if ready:
                try:
                    chunk = os.read(leader, 65536)
                except OSError:  # the other side closed: the command ended
                    break
                if not chunk:
                    break
                out += chunk
            elif proc.poll() is not None:
                break
        else:
            raise AssertionError(f"plan did not end within {timeout_s} s")
        return proc.wait(timeout=10), out.decode(errors="replace")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        os.close(leader)


def test_on_a_terminal_plan_shows_elapsed_best_and_bound(tmp_path):
    code, out = _run_in_terminal(PLAN + ["--planner", "hbfs", "-o", str(tmp_path / "p.json")])
    assert code == 0, out[-2000:]
    assert "planning 4.1 with hbfs:" in out and "lower bound 5" in out, out[-2000:]
    assert "solved with" in out  # the summary line still comes last


def test_without_a_terminal_or_with_json_there_is_no_status_line(tmp_path):
    res = subprocess.run(PLAN + ["--planner", "hbfs", "-o", str(tmp_path / "p.json")], capture_output=True,
                         text=True, timeout=240)
    assert res.returncode == 0 and "lower bound" not in res.stdout + res.stderr
    code, out = _run_in_terminal(PLAN + ["--planner", "hbfs", "--json"])
    assert code == 0 and "lower bound" not in out and '"solved": true' in out
