"""The percept-plan-act loop on the sim cell, end to end (capture -> run), and its refusals."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.conftest import DATA
from remp_robot.cli.main import _register, app
from remp_robot.config import Config, with_overrides
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.model.io import scene_to_dict, write_json
from remp_robot.model.scene import Scene

pytestmark = pytest.mark.slow  # whole loop runs on the sim cell: started first when run in parallel

CASE = DATA / "paper40-4.1.json"  # 4 objects, 3 of them pushed


def _invoke(args):
    _register()
    return CliRunner().invoke(app, args)


@pytest.fixture(scope="module")
def goal_photo(tmp_path_factory):
    out = tmp_path_factory.mktemp("goal") / "goal.png"
    res = _invoke(["capture", "--backend", "sim", "--scene", str(CASE), "--state", "goal", "--out", str(out),
                   "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["path"] == str(out)
    return out


def test_goal_photo_keeps_its_scale(goal_photo):
    from remp_robot.perception.goal_photo import read_goal_photo

    view, w, d = read_goal_photo(goal_photo)
    assert (w, d) == (0.78, 0.52)
    assert view.grid.shape == (260, 390)  # 2 mm per pixel
    assert np.nanmax(view.height) == pytest.approx(0.05, abs=0.003)


def test_the_loop_solves_a_four_object_case_in_sim_and_records_it(goal_photo, tmp_path):
    from remp_robot.session.reader import read_session

    res = _invoke(["run", "--goal", str(goal_photo), "--backend", "sim", "--scene", str(CASE),
                   "--planner", "hbfs", "--workers", "1", "--json", "--record", str(tmp_path / "s")])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["success"] is True
    # How many actions depends on the seed's HBFS plan on the perceived scene: on one such scene
    # seeds 0-3 gave 5 to 19 actions with the planner before and after issue 13 alike, so the
    # count is a benchmark number (docs/benchmarks.md); here it only has to fit the action cap.
    assert 4 <= out["actions"] <= 20
    assert out["session"] == str(tmp_path / "s")
    session = read_session(tmp_path / "s")
    assert len(session.steps) == out["steps"]
    assert len(out["objects"]) == 4
    for e in out["objects"].values():
        assert e["position_error_m"] <= 0.005 and e["angle_error_rad"] <= np.radians(3)


def test_a_goal_with_a_missing_object_is_refused_before_any_motion(tmp_path, goal_photo):
    scene = load_scene(CASE)
    # The table holds one object more than the goal photo shows.
    extra = scene.objects[3]
    moved = type(extra)(**{**extra.__dict__, "id": "extra", "start": np.array([0.70, 0.45, 0.0]),
                            "goal": np.array([0.70, 0.45, 0.0])})
    bigger = Scene(scene.name, scene.workspace, scene.objects + (moved,))
    path = tmp_path / "bigger.json"
    write_json(path, scene_to_dict(bigger))
    res = _invoke(["run", "--goal", str(goal_photo), "--backend", "sim", "--scene", str(path), "--planner", "hbfs",
                   "--workers", "1", "--no-record"])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output


def test_bad_goal_photos_are_clear_errors(tmp_path):
    import cv2

    plain = tmp_path / "plain.png"
    cv2.imwrite(str(plain), np.zeros((10, 10, 3), np.uint8))
    res = _invoke(["run", "--goal", str(plain), "--backend", "sim", "--scene", str(CASE), "--no-record"])
    assert res.exit_code == 2 and "remp-goal/1" in res.output
    res = _invoke(["run", "--goal", str(tmp_path / "none.png"), "--backend", "sim", "--scene", str(CASE),
                   "--no-record"])
    assert res.exit_code == 2 and "no such goal photo" in res.output


def test_dry_run_plans_and_lists_commands_without_moving(goal_photo):
    from remp_robot.backends.cell import make_cell
    from remp_robot.backends.dryrun import DryRunCell
    from remp_robot.execution.survey import go_to_survey
    from remp_robot.loop.observe import run_on_cell
    from remp_robot.perception.goal_photo import read_goal_photo

    scene = load_scene(CASE)
    cfg = with_overrides(Config(), {"loop": {"planner": "hbfs"}, "planning": {"workers": 1}})
    view, w, d = read_goal_photo(goal_photo)
    with make_cell("sim", cfg, scene=scene) as sim:
        assert go_to_survey(sim.robot, cfg, scene.workspace).ok  # dry runs look from where the arm is
        tcp0 = sim.robot.state().tcp_pose_in_base
        before = sim.world.state()
        with DryRunCell(sim) as cell:
            result = run_on_cell(cell, cfg, view, declared=scene)
        assert sim.robot.is_connected
        assert np.allclose(sim.world.state(), before, atol=1e-3)  # nothing moved
        assert np.allclose(sim.robot.state().tcp_pose_in_base, tcp0, atol=1e-6)
    kinds = [c["kind"] for c in result.dry_run_commands]
    plan = result.steps[0].plan
    assert plan is not None and plan.n_actions >= 4
    assert kinds.count("vacuum") == 2 * plan.n_actions  # a grip and a release per action
    assert "move_linear" in kinds and "dry run" in result.stopped
    assert len(cell.arm.commands) + len(cell.gripper.commands) == len(kinds)  # the recording cell got them all


def test_ur_backend_refusals_are_clear(goal_photo):
    res = _invoke(["run", "--goal", str(goal_photo), "--backend", "ur", "--set", "ur.host=null", "--no-record"])
    assert res.exit_code == 2 and "robot's address" in res.output
    # Nothing listens on this loopback port range for RTDE: refused within the handshake bound.
    res = _invoke(["run", "--goal", str(goal_photo), "--backend", "ur", "--robot-ip", "127.0.0.1",
                   "--set", "ur.timeout_s=1.0", "--yes", "--no-record"])
    assert res.exit_code == 2, res.output
    assert "127.0.0.1" in res.output and "Traceback" not in res.output


def test_a_low_fence_refuses_the_sim_survey_before_anything_moves(goal_photo):
    res = _invoke(["run", "--goal", str(goal_photo), "--backend", "sim", "--scene", str(CASE),
                   "--set", "cell.fence_max_z_m=0.2", "--no-record", "--json"])
    assert res.exit_code == 1, res.output
    out = json.loads(res.stdout)
    assert out["actions"] == 0 and out["steps"] == 0
    assert "survey move: fence: refused by the safety fence" in out["stopped"] and "z max face" in out["stopped"]


def test_a_goal_photo_for_another_table_is_refused(goal_photo):
    res = _invoke(["run", "--goal", str(goal_photo), "--backend", "sim", "--scene", str(CASE),
                   "--set", "cell.workspace_size_m=[1.0,0.6]", "--no-record"])
    assert res.exit_code == 2, res.output
    assert "is for a 0.78 x 0.52 m table, the cell's is 1 x 0.6 m (cell.workspace_size_m)" in res.output


def test_sigterm_stops_a_sim_run_and_closes_its_session_like_ctrl_c(goal_photo, tmp_path):
    import signal
    import subprocess
    import sys
    import time

    session = tmp_path / "s"
    cmd = [sys.executable, "-m", "remp_robot.cli.main", "run", "--goal", str(goal_photo), "--backend", "sim",
           "--scene", str(CASE), "--planner", "hbfs", "--workers", "1", "--record", str(session), "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:  # until the first step is on disk
            index = session / "session.json"
            if index.exists() and json.loads(index.read_text())["steps"] >= 1:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    assert proc.returncode == 1, err
    assert "the run was stopped by SIGTERM; remp-robot stopped the arm where it was" in err
    got = json.loads(out)  # --json: still exactly one object on stdout
    assert got["success"] is False and got["session"] == str(session) and got["stopped"].startswith("stopped by SIGTERM")
    doc = json.loads((session / "session.json").read_text())
    assert doc["outcome"] == "error" and "Terminated: SIGTERM" in doc["error"]


def test_capture_on_the_lab_cell_goes_through_the_registry_and_its_refusals(tmp_path):
    res = _invoke(["capture", "--backend", "ur", "--set", "ur.host=null", "--out", str(tmp_path / "g.png")])
    assert res.exit_code == 2 and "robot's address" in res.output
    res = _invoke(["capture", "--backend", "ur", "--robot-ip", "127.0.0.1", "--set", "ur.timeout_s=1.0", "--yes",
                   "--out", str(tmp_path / "g.png")])
    assert res.exit_code == 2 and "127.0.0.1" in res.output and "Traceback" not in res.output
