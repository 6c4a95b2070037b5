"""A real `bench loop --backend sim` on two one-object cases (a pick-n-place, a push): the rows, and resuming them."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from remp_robot.bench.rows import read_rows
from remp_robot.model.io import scene_to_dict, write_json
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from tests.conftest import FAST_MOTION, as_sets

BOX = np.array([[-0.03, -0.03], [0.03, -0.03], [0.03, 0.03], [-0.03, 0.03]])


def _bench(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "remp_robot", "bench", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_loop_in_sim_gives_a_row_scored_by_the_truth(tmp_path):
    obj = ObjectSpec("o0", BOX, 0.04, Primitive.PICK_PLACE, np.array([0.25, 0.2, 0.0]), np.array([0.5, 0.3, 0.5]))
    case = tmp_path / "cases" / "one.json"
    case.parent.mkdir()
    write_json(case, scene_to_dict(Scene("one", Workspace(0.78, 0.52), (obj,))))
    pushed = ObjectSpec("p0", BOX * 1.5, 0.07, Primitive.PUSH, np.array([0.55, 0.35, 0.0]), np.array([0.30, 0.30, 0.3]))
    write_json(case.parent / "push.json", scene_to_dict(Scene("push", Workspace(0.78, 0.52), (pushed,))))
    out = tmp_path / "loop"
    res = _bench("loop", str(case.parent), "--backend", "sim", "--out", str(out), "--timeout", "240", "--json",
                 "--set", "planning.workers=1", *as_sets(FAST_MOTION))
    assert res.returncode in (0, 1), res.stderr[-2000:]
    payload = json.loads(res.stdout)
    assert payload["rows"] == 2 and payload["tables"][0]["bench"] == "loop"
    row, push = sorted(read_rows(out), key=lambda r: r.case)
    assert push.case == "push" and push.outcome.value == "solved", push.error
    assert push.figures["at_goal"] and push.figures["actions"] >= 1 and push.figures["turned"] == ""
    assert row.bench == "loop" and row.case == "one" and row.settings["backend"] == "sim"
    assert row.command.startswith("remp-robot bench loop") and row.machine
    assert row.outcome.value == "solved", row.error
    f = row.figures
    assert f["at_goal"] and f["open_loop_actions"] == 1 and f["actions"] >= 1 and f["robot_time_s"] > 0
    assert f["worst_position_error_m"] <= 0.005 and f["worst_object"] == "o0"
    assert f["look_s"] > 0 and 0 < f["first_plan_s"] <= f["plan_s"] < f["wall_s"]  # the loop's own time
    assert (out / "runs" / "one.s0" / "goal.png").is_file()
    # Resuming a finished folder runs nothing and keeps the row.
    again = _bench("loop", str(case.parent), "--backend", "sim", "--resume", str(out), "--timeout", "240", "--json",
                   "--set", "planning.workers=1", *as_sets(FAST_MOTION), timeout=120)
    assert again.returncode == 0, again.stderr[-2000:]
    assert sorted(read_rows(out), key=lambda r: r.case) == [row, push]
