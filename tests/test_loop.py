"""The percept-plan-act loop on the sim cell, end to end (capture -> run), and its refusals."""
from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import DATA
from remp_robot.cli.main import _register, app
from remp_robot.config import Config, with_overrides
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.model.io import scene_to_dict, write_json
from remp_robot.model.scene import Scene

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


def test_the_loop_solves_a_four_object_case_in_sim(goal_photo):
    res = _invoke(["run", "--goal", str(goal_photo), "--backend", "sim", "--scene", str(CASE),
                   "--planner", "hbfs", "--workers", "1", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["success"] is True
    assert 4 <= out["actions"] <= 12
    assert out["session"] is None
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
                   "--workers", "1"])
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output


def test_bad_goal_photos_are_clear_errors(tmp_path):
    import cv2

    plain = tmp_path / "plain.png"
    cv2.imwrite(str(plain), np.zeros((10, 10, 3), np.uint8))
    res = _invoke(["run", "--goal", str(plain), "--backend", "sim", "--scene", str(CASE)])
    assert res.exit_code == 2 and "remp-goal/1" in res.output
    res = _invoke(["run", "--goal", str(tmp_path / "none.png"), "--backend", "sim", "--scene", str(CASE)])
    assert res.exit_code == 2 and "no such goal photo" in res.output
