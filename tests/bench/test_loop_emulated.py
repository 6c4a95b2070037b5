"""A real `bench loop --backend emulated` on a one-object case: a fresh `emulate serve`, the
lab path's `run --backend ur`, and the emulator's own truth in the row."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rtde_control")
pytest.importorskip("pyrealsense2")

from remp_robot.bench.rows import read_rows  # noqa: E402
from remp_robot.model.io import scene_to_dict, write_json  # noqa: E402
from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace  # noqa: E402
from tests.conftest import FAST_MOTION, as_sets  # noqa: E402

BOX = np.array([[-0.04, -0.03], [0.04, -0.03], [0.04, 0.03], [-0.04, 0.03]])


@pytest.mark.slow  # a whole case in real time on the emulated cell
def test_loop_on_the_emulated_cell_gives_a_row_scored_by_the_emulator(tmp_path):
    obj = ObjectSpec("o0", BOX, 0.04, Primitive.PICK_PLACE, np.array([0.25, 0.28, 0.3]), np.array([0.45, 0.22, 0.0]))
    case = tmp_path / "one.json"
    write_json(case, scene_to_dict(Scene("one", Workspace(0.78, 0.52), (obj,))))
    out = tmp_path / "loop"
    # as tests/e2e/test_lab_path.py runs the lab path on a loaded 2-core box: a short HBFS
    # budget, one planner worker, a 1 Hz RTDE watchdog
    res = subprocess.run([sys.executable, "-m", "remp_robot", "bench", "loop", str(case), "--backend", "emulated",
                          "--planner", "hbfs", "--timeout", "400", "--out", str(out), "--json",
                          "--set", "planning.workers=1", "--set", "planning.budget_s=2",
                          "--set", "ur.watchdog_hz=1", *as_sets(FAST_MOTION)], capture_output=True, text=True,
                         timeout=700)
    assert res.returncode in (0, 1), res.stderr[-2000:]
    assert json.loads(res.stdout)["rows"] == 1
    (row,) = read_rows(out)
    run = out / "runs" / "one.s0"
    assert row.bench == "loop" and row.settings["backend"] == "emulated"
    assert row.outcome.value == "solved", (row.error, (run / "run.log").read_text()[-2000:])
    f = row.figures
    assert f["at_goal"] and f["loop_says_at_goal"] and f["open_loop_actions"] == 1 and f["actions"] >= 1
    assert f["worst_object"] == "o0" and f["worst_position_error_m"] <= 0.005
    assert f["look_s"] > 0 and 0 < f["first_plan_s"] <= f["plan_s"]  # from run --json's timings_s
    state = json.loads((run / "emulator_state.json").read_text())  # the truth came from `emulate state`
    assert state["objects"]["o0"]["position_error_m"] == pytest.approx(f["worst_position_error_m"], abs=1e-6)
    assert state["safety_mode"] == "normal" and state["held"] is None
    assert (run / "goal.png").is_file() and (run / "emulator.log").is_file()
