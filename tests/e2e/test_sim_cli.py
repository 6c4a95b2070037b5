"""``remp-robot sim``: plan execution and the perception-free loop, through the CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.conftest import DATA, make_scene, obj, rect
from remp_robot.cli.main import _register, app
from remp_robot.model.io import plan_to_dict, scene_to_dict, write_json
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import Primitive


pytestmark = pytest.mark.slow  # executes plans in the sim cell: started first when run in parallel

def _invoke(args):
    _register()
    return CliRunner().invoke(app, args)


def test_sim_executes_a_plan_and_reports_the_contract_keys(tmp_path):
    report = tmp_path / "run.json"
    res = _invoke(["sim", str(DATA / "scene-5.1.json"), "--plan", str(DATA / "plan-5.1.json"), "--json",
                   "--report", str(report)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["success"] is True and out["actions_executed"] == 10
    assert 30.0 < out["robot_time_s"] < 200.0
    assert set(out["objects"]) == {"o0", "o1", "o2", "o3", "o4"}
    for e in out["objects"].values():
        assert e["position_error_m"] < 0.005 and e["angle_error_rad"] < np.radians(3)
    full = json.loads(report.read_text())
    assert len(full["action_reports"]) == 10
    assert all(a["status"] == "ok" for a in full["action_reports"])


def test_sim_plans_and_executes_with_the_true_state(tmp_path):
    scene = make_scene(
        obj("a", rect(0.10, 0.08), [0.25, 0.26, 0.0], [0.45, 0.26, 0.0]),
        obj("b", rect(0.10, 0.08), [0.45, 0.26, 0.0], [0.25, 0.26, 0.0], "push"),
    )
    path = tmp_path / "swap.json"
    write_json(path, scene_to_dict(scene))
    res = _invoke(["sim", str(path), "--planner", "hbfs", "--workers", "1", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["success"] is True and out["actions_executed"] >= 3  # a swap needs a third move


def test_sim_failed_plan_exits_1_and_bad_input_exits_2(tmp_path):
    scene = make_scene(obj("a", rect(0.10, 0.08), [0.25, 0.26, 0.0], [0.45, 0.26, 0.0]))
    path = tmp_path / "one.json"
    write_json(path, scene_to_dict(scene))
    short = Plan("t", "hand", False, [Action("a", Primitive.PICK_PLACE, np.array([[0.25, 0.26, 0.0],
                                                                                 [0.35, 0.26, 0.0]]))])
    plan = tmp_path / "short.json"
    write_json(plan, plan_to_dict(short))
    res = _invoke(["sim", str(path), "--plan", str(plan), "--json"])
    assert res.exit_code == 1
    out = json.loads(res.stdout)
    assert out["success"] is False and out["objects"]["a"]["position_error_m"] > 0.09
    assert _invoke(["sim", str(path)]).exit_code == 2  # neither --plan nor --planner
    assert _invoke(["sim", str(path), "--planner", "nope"]).exit_code == 2
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "remp-plan/1", "actions": [{"object": "zz"}]}')
    res = _invoke(["sim", str(path), "--plan", str(bad)])
    assert res.exit_code == 2 and "Traceback" not in res.output


def test_sim_reads_its_settings_from_a_cell_profile(tmp_path, monkeypatch):
    """`--cell NAME` on `sim`: the profile's keys apply (here: at most one action)."""
    monkeypatch.setenv("REMP_ROBOT_CELLS", str(tmp_path / "cells"))
    (tmp_path / "cells" / "bench").mkdir(parents=True)
    (tmp_path / "cells" / "bench" / "cell.yaml").write_text("planning:\n  max_actions: 1\n")
    args = ["sim", str(DATA / "scene-5.1.json"), "--planner", "hbfs", "--workers", "1", "--json"]
    res = _invoke(args + ["--cell", "bench"])
    assert res.exit_code == 1, res.output  # no plan of one action solves 5.1: nothing is executed
    assert json.loads(res.stdout)["actions_executed"] == 0
    res = _invoke(args + ["--cell", "bench", "--set", "planning.max_actions=40"])  # --set comes after the profile
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["actions_executed"] > 1
