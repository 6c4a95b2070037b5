"""The project's plan validator (geometry/plan_check.py) and ``remp-robot check``.

Crafted plans on a small hand-made case ("corridor": a wall across the middle of the
table) and on the shared example (tests/data/scene-5.1.json, plan-5.1.json) must be
rejected for the right reason, or accepted with the right ``reached_goal``.
"""
from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

import numpy as np

from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.scene_rules import load_scene, validated
from remp_robot.model.io import plan_from_dict, scene_from_dict
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import Primitive

from tests.conftest import DATA


def square(h: float, cx: float = 0.0, cy: float = 0.0) -> list:
    return [[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]]


def rect(hx: float, hy: float) -> list:
    return [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]


# A 1.0 x 0.5 table.  'w' is a wall from y = 0.1 to 0.4 at x = 0.48..0.52; 'p' (push) must
# get from the left of it to the right; 'k', 'r', 't' are pick_place objects.
CORRIDOR = {
    "format": "remp-scene/1", "name": "corridor", "workspace": {"width": 1.0, "depth": 0.5},
    "objects": [
        {"id": "p", "polygon": square(0.03), "height": 0.04, "primitive": "push",
         "start": [0.1, 0.25, 0.0], "goal": [0.9, 0.25, 0.0]},
        {"id": "w", "polygon": rect(0.02, 0.15), "height": 0.05, "primitive": "push",
         "start": [0.5, 0.25, 0.0], "goal": [0.5, 0.25, 0.0]},
        {"id": "k", "polygon": square(0.025), "height": 0.03, "primitive": "pick_place",
         "start": [0.2, 0.08, 0.0], "goal": [0.2, 0.42, 0.0]},
        {"id": "r", "polygon": rect(0.04, 0.02), "height": 0.03, "primitive": "pick_place",
         "start": [0.8, 0.08, 0.0], "goal": [0.8, 0.42, 0.3]},
        {"id": "t", "polygon": [[-0.03, -0.02], [0.03, -0.02], [0.0, 0.03]], "height": 0.03,
         "primitive": "pick_place", "start": [0.35, 0.08, 0.0], "goal": [0.35, 0.08, 0.0]},
    ],
}
SCENE = validated(scene_from_dict(CORRIDOR, "corridor.json"), "corridor.json")
AROUND = [[0.1, 0.25, 0.0], [0.1, 0.45, 0.0], [0.9, 0.45, 0.0], [0.9, 0.25, 0.0]]  # above the wall


def act(obj: str, prim: str, *path) -> dict:
    return {"object": obj, "primitive": prim, "path": [list(p) for p in path]}


def plan(*actions) -> dict:
    return {"format": "remp-plan/1", "scene": "corridor", "planner": "test", "solved": True,
            "actions": list(actions)}


SOLUTION = plan(
    act("p", "push", *AROUND),
    act("k", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.42, 0.0]),
    act("r", "pick_place", [0.8, 0.08, 0.0], [0.8, 0.42, 0.3 + math.pi]),  # the rectangle turned by pi
)


def verdict(doc: dict, scene=SCENE):
    return check_plan(scene, plan_from_dict(doc, "crafted-plan.json"))


def only_error(v, *words):
    assert not v.valid and len(v.errors) == 1, v.errors
    for w in words:
        assert w in v.errors[0], (w, v.errors[0])


# ---------------------------------------------------------------------------------------
# accepted plans


def test_solution_is_valid_and_reaches_goal():
    v = verdict(SOLUTION)
    assert v.valid and v.reached_goal and v.errors == []
    assert v.actions == 3 and v.push_actions == 1
    assert v.path_length_m == pytest.approx(1.2 + math.hypot(0, 0.34) + 0.34)


def test_symmetric_object_turned_by_pi_is_at_goal():
    # 'r' is a rectangle centred on its frame origin: at goal + pi it covers the goal footprint
    v = verdict(SOLUTION)
    assert v.reached_goal
    for turn in (math.pi, -math.pi, 3 * math.pi, 2 * math.pi):
        doc = copy.deepcopy(SOLUTION)
        doc["actions"][2]["path"][1][2] = 0.3 + turn
        assert verdict(doc).reached_goal, turn


def test_asymmetric_object_turned_by_pi_is_not_at_goal():
    # 't' is a triangle, at goal from the start; turning it by pi leaves its goal
    doc = copy.deepcopy(SOLUTION)
    doc["actions"].append(act("t", "pick_place", [0.35, 0.08, 0.0], [0.35, 0.08, math.pi]))
    v = verdict(doc)
    assert v.valid and not v.reached_goal
    doc["actions"][-1]["path"][1][2] = 2 * math.pi  # a full turn is the same pose
    v = verdict(doc)
    assert v.valid and v.reached_goal


def test_nearly_at_goal_within_iou():
    doc = copy.deepcopy(SOLUTION)
    doc["actions"][1]["path"][1] = [0.20005, 0.42005, 0.001]  # 0.05 mm and 1 mrad off: IoU ~ 0.995
    assert verdict(doc).reached_goal
    doc["actions"][1]["path"][1] = [0.205, 0.42, 0.0]  # 5 mm off a 50 mm square: IoU 0.82
    v = verdict(doc)
    assert v.valid and not v.reached_goal


def test_valid_plan_that_does_not_reach_goal():
    v = verdict(plan(SOLUTION["actions"][0]))
    assert v.valid and not v.reached_goal


def test_empty_plan():
    v = verdict(plan())
    assert v.valid and not v.reached_goal and v.actions == 0


def test_example_plan_is_valid_and_reaches_goal():
    scene = load_scene(DATA / "scene-5.1.json")
    doc = json.loads((DATA / "plan-5.1.json").read_text())
    v = check_plan(scene, plan_from_dict(doc))
    assert v.valid and v.reached_goal and v.errors == []
    assert v.actions == 10 and v.push_actions == 3
    # the plan without its last action leaves o4 off its goal
    doc["actions"].pop()
    v = check_plan(scene, plan_from_dict(doc))
    assert v.valid and not v.reached_goal


def test_angles_compared_modulo_two_pi():
    doc = copy.deepcopy(SOLUTION)
    for a in doc["actions"]:
        for p in a["path"]:
            p[2] += 4 * math.pi
    v = verdict(doc)
    assert v.valid and v.reached_goal


def test_touching_is_allowed():
    # 'k' placed flush against the wall's left face (x = 0.48) and against the table edge (y = 0.5)
    v = verdict(plan(act("k", "pick_place", [0.2, 0.08, 0.0], [0.455, 0.25, 0.0]),
                     act("p", "push", [0.1, 0.25, 0.0], [0.1, 0.47, 0.0])))
    assert v.valid, v.errors


def test_containment_tolerance():
    ok = verdict(plan(act("k", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.475 + 0.00005, 0.0])))
    assert ok.valid, ok.errors  # 0.05 mm over the edge: inside the 0.1 mm tolerance
    only_error(verdict(plan(act("k", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.475 + 0.0002, 0.0]))),
               "place pose hits the table edge")


def test_start_tolerance():
    ok = verdict(plan(act("k", "pick_place", [0.2009, 0.08, 0.009], [0.2, 0.42, 0.0])))
    assert ok.valid, ok.errors  # 0.9 mm and 9 mrad: within 1 mm / 0.01 rad


# ---------------------------------------------------------------------------------------
# rejected plans


def test_place_pose_overlapping_another_object():
    only_error(verdict(plan(act("k", "pick_place", [0.2, 0.08, 0.0], [0.5, 0.3, 0.0]))),
               "action 0", "(k, pick_place)", "place pose hits 'w'")


def test_place_pose_overlapping_a_moved_object():
    # 'p' was pushed to (0.1, 0.45); placing 'k' there afterwards must hit 'p', not the start of 'p'
    v = verdict(plan(act("p", "push", [0.1, 0.25, 0.0], [0.1, 0.45, 0.0]),
                     act("k", "pick_place", [0.2, 0.08, 0.0], [0.12, 0.44, 0.0])))
    only_error(v, "action 1", "place pose hits 'p'")
    ok = verdict(plan(act("p", "push", [0.1, 0.25, 0.0], [0.1, 0.45, 0.0]),
                      act("k", "pick_place", [0.2, 0.08, 0.0], [0.1, 0.25, 0.0])))
    assert ok.valid, ok.errors


def test_push_path_crossing_an_obstacle():
    # both end points are valid poses, the straight segment between them goes through the wall
    doc = plan(act("p", "push", [0.1, 0.25, 0.0], [0.9, 0.25, 0.0]))
    for pose in doc["actions"][0]["path"]:
        assert verdict(plan(act("p", "pick_place", [0.1, 0.25, 0.0], pose))).errors == [
            "action 0 (p, pick_place): object may only be pushed"]
    only_error(verdict(doc), "action 0", "(p, push)", "push path hits 'w'")


def test_push_path_crossing_a_thin_corner():
    # the segment passes the wall's top corner (y = 0.4) with 1 mm of overlap: found by the 2 mm steps
    doc = plan(act("p", "push", [0.1, 0.43 - 0.001, 0.0], [0.9, 0.43 - 0.001, 0.0]))
    doc["actions"].insert(0, act("p", "push", [0.1, 0.25, 0.0], [0.1, 0.429, 0.0]))
    only_error(verdict(doc), "action 1", "push path hits 'w'")
    doc["actions"][1]["path"] = [[0.1, 0.429, 0.0], [0.1, 0.431, 0.0], [0.9, 0.431, 0.0]]
    assert verdict(doc).valid


def test_push_path_sweeping_off_the_table_between_valid_waypoints():
    # 'r' (80 x 40 mm) at x = 0.96 is 0.02 m from the right edge; a quarter turn in place is
    # valid at both ends only with the turned pose moved, the sweep in between leaves the table
    doc = plan(act("r", "push", [0.8, 0.08, 0.0], [0.955, 0.08, 0.0]),
               act("r", "push", [0.955, 0.08, 0.0], [0.975, 0.1, math.pi / 2]))
    v = verdict(doc)
    only_error(v, "action 1", "push path hits the table edge")


def test_pick_place_on_a_push_only_object():
    only_error(verdict(plan(act("p", "pick_place", [0.1, 0.25, 0.0], [0.9, 0.25, 0.0]))),
               "action 0", "(p, pick_place)", "object may only be pushed")


def test_pushing_a_pick_place_object_is_allowed():
    v = verdict(plan(act("k", "push", [0.2, 0.08, 0.0], [0.3, 0.2, 0.5], [0.2, 0.42, 0.0])))
    assert v.valid, v.errors


@pytest.mark.parametrize("start", [[0.21, 0.08, 0.0], [0.2, 0.0811, 0.0], [0.2, 0.08, 0.011], [0.9, 0.25, 0.0]])
def test_path_not_starting_where_the_object_is(start):
    only_error(verdict(plan(act("k", "pick_place", start, [0.2, 0.42, 0.0]))),
               "action 0", "path starts at", "object is at")


def test_path_start_follows_earlier_actions():
    # the second action must start where the first one left 'k', not at its scene start
    v = verdict(plan(act("k", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.3, 0.0]),
                     act("k", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.42, 0.0])))
    only_error(v, "action 1", "path starts at [0.2, 0.08, 0.0]", "object is at [0.2, 0.3, 0.0]")


def test_unknown_object():
    only_error(verdict(plan(act("zz", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.42, 0.0]))),
               "action 0", "zz", "unknown object")


@pytest.mark.parametrize("place", [[0.2, 0.49, 0.0], [-0.01, 0.25, 0.0], [1.2, 0.25, 0.0], [0.2, 0.02, 0.8]])
def test_off_table_place(place):
    only_error(verdict(plan(act("k", "pick_place", [0.2, 0.08, 0.0], place))),
               "action 0", "place pose hits the table edge")


def test_every_error_is_reported():
    v = verdict(plan(act("zz", "push", [0, 0, 0], [0.1, 0.1, 0]),
                     act("p", "pick_place", [0.1, 0.25, 0.0], [0.5, 0.25, 0.0]),
                     act("k", "pick_place", [0.3, 0.08, 0.0], [0.2, 0.6, 0.0])))
    assert not v.valid and len(v.errors) == 5, v.errors
    text = "\n".join(v.errors)
    for w in ("unknown object", "may only be pushed", "place pose hits 'w'", "path starts at", "the table edge"):
        assert w in text


def test_far_off_table_push_waypoint_is_cheap():
    # before the fix, interpolating a push towards (1e6, 0.25) asked for 5e8 poses (minutes, GBs).
    # The Plan is built directly: check_plan takes plans from planners too, not only from files
    # (whose reader may bound coordinates).
    t0 = time.perf_counter()
    for far in (999.0, 1e6, 1e300, -1e12):
        path = np.array([[0.1, 0.25, 0.0], [far, 0.25, 0.0], [0.1, 0.45, 0.0]])
        v = check_plan(SCENE, Plan("corridor", "test", True, [Action("p", Primitive.PUSH, path)]))
        only_error(v, "push path hits the table edge")
    assert time.perf_counter() - t0 < 5.0


def test_odd_object_ids_give_one_line_errors():
    v = verdict(plan(act("bad\nid", "pick_place", [0.2, 0.08, 0.0], [0.2, 0.42, 0.0])))
    assert not v.valid and len(v.errors) == 1 and len(v.errors[0].splitlines()) == 1, v.errors
    assert "unknown object" in v.errors[0] and "'bad\\nid'" in v.errors[0]


def test_off_table_waypoint_still_reports_obstacles_between_on_table_waypoints():
    doc = plan(act("p", "push", [0.1, 0.25, 0.0], [0.9, 0.25, 0.0], [5.0, 0.25, 0.0]))
    only_error(verdict(doc), "push path hits the table edge, 'w'")


def test_off_centre_symmetric_object_turned_by_pi_is_at_goal():
    # a square centred at (0.08, 0) in its own frame; at (0.66, 0.25, pi) it lies exactly on
    # its goal footprint at (0.5, 0.25, 0): both cover [0.55, 0.61] x [0.22, 0.28]
    doc = {"format": "remp-scene/1", "name": "offset", "workspace": {"width": 1.0, "depth": 0.5},
           "objects": [{"id": "a", "polygon": square(0.03, cx=0.08), "height": 0.03, "primitive": "push",
                        "start": [0.3, 0.25, 0.0], "goal": [0.5, 0.25, 0.0]}]}
    scene = validated(scene_from_dict(doc), "<scene>")
    v = verdict(plan(act("a", "push", [0.3, 0.25, 0.0], [0.66, 0.25, math.pi])), scene)
    assert v.valid
    assert v.reached_goal


# ---------------------------------------------------------------------------------------
# remp-robot check SCENE [PLAN] --json, in a subprocess

CLI = [sys.executable, "-m", "remp_robot.cli.main"]
# the console script's entry point (pyproject: remp-robot = remp_robot.cli.main:main)
SCRIPT_CLI = [sys.executable, "-c", "import sys; from remp_robot.cli.main import main; sys.argv[0] = 'remp-robot'; main()"]


def run_cli(*args, cli=CLI):
    return subprocess.run([*cli, *map(str, args)], capture_output=True, text=True, timeout=120)


def check_json(*args, code: int):
    r = run_cli("check", *args, "--json")
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    lines = r.stdout.splitlines()
    assert len(lines) == 1, r.stdout  # exactly one JSON object, nothing else on stdout
    out = json.loads(lines[0])
    assert isinstance(out, dict) and {"valid", "reached_goal", "errors"} <= set(out)
    assert isinstance(out["valid"], bool) and isinstance(out["errors"], list)
    assert out["valid"] == (not out["errors"])
    return out


def bad_input(*args):
    r = run_cli("check", *args, "--json")
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert r.stdout == ""
    assert len(r.stderr.splitlines()) == 1, r.stderr
    return r.stderr


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")

    def w(name, doc):
        (d / name).write_text(doc if isinstance(doc, str) else json.dumps(doc))
        return d / name

    overlap = copy.deepcopy(CORRIDOR)
    overlap["objects"][2]["start"] = [0.5, 0.3, 0.0]
    return {
        "scene": w("corridor.json", CORRIDOR),
        "solution": w("solution.json", SOLUTION),
        "partial": w("partial.json", plan(SOLUTION["actions"][0])),
        "crossing": w("crossing.json", plan(act("p", "push", [0.1, 0.25, 0.0], [0.9, 0.25, 0.0]))),
        "lift": w("lift.json", plan(act("k", "lift", [0.2, 0.08, 0.0], [0.2, 0.42, 0.0]))),
        "overlap": w("overlap.json", overlap),
        "not-json": w("not-json.json", "{\"format\": \"remp-plan/1\", "),
        "missing": d / "no-such-file.json",
    }


def test_cli_scene_only(files):
    out = check_json(files["scene"], code=0)
    assert out == {**out, "valid": True, "reached_goal": None, "errors": []}


def test_cli_valid_plan_reaching_goal(files):
    out = check_json(files["scene"], files["solution"], code=0)
    assert out["valid"] is True and out["reached_goal"] is True and out["errors"] == []


def test_cli_shared_example():
    out = check_json(DATA / "scene-5.1.json", DATA / "plan-5.1.json", code=0)
    assert out["valid"] is True and out["reached_goal"] is True


def test_cli_valid_plan_not_reaching_goal(files):
    out = check_json(files["scene"], files["partial"], code=1)
    assert out["valid"] is True and out["reached_goal"] is False


def test_cli_invalid_plan(files):
    out = check_json(files["scene"], files["crossing"], code=1)
    assert out["valid"] is False and out["reached_goal"] is False
    assert len(out["errors"]) == 1 and "push path hits 'w'" in out["errors"][0]


def test_cli_plan_breaking_a_format_rule_is_a_verdict(files):
    out = check_json(files["scene"], files["lift"], code=1)
    assert out["valid"] is False and out["reached_goal"] is False
    assert "unknown primitive 'lift'" in out["errors"][0] and "lift.json" in out["errors"][0]


def test_cli_invalid_scene(files):
    out = check_json(files["overlap"], code=1)
    assert out["valid"] is False and out["reached_goal"] is None
    assert "overlaps" in out["errors"][0] and "'k'" in out["errors"][0]
    out = check_json(files["overlap"], files["solution"], code=1)
    assert out["valid"] is False and out["reached_goal"] is False


def test_cli_missing_scene_file(files):
    assert "no-such-file.json" in bad_input(files["missing"])


def test_cli_missing_plan_file(files):
    assert "no-such-file.json" in bad_input(files["scene"], files["missing"])


def test_cli_plan_not_json(files):
    assert "not-json.json" in bad_input(files["scene"], files["not-json"])
    assert "not valid JSON" in bad_input(files["not-json"])


def test_cli_human_output_has_the_same_exit_codes(files):
    for args, code in (((files["scene"], files["solution"]), 0), ((files["scene"], files["crossing"]), 1),
                       ((files["scene"], files["missing"]), 2)):
        r = run_cli("check", *args)
        assert r.returncode == code and "Traceback" not in r.stderr, (r.returncode, r.stderr)


def test_console_script_entry_point(files):
    # python -m ran a second copy of cli/main.py as __main__, whose app had no verbs (fixed in 9c64a88)
    r = run_cli("check", files["scene"], files["solution"], "--json", cli=SCRIPT_CLI)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert json.loads(r.stdout)["reached_goal"] is True


@pytest.mark.parametrize("args", [["check", "--json"], ["check", "a.json", "--bogus"], ["no-such-verb"]])
def test_usage_errors_exit_2_with_one_line(args):
    # main() used to handle usage errors with 'import click', which typer >= 0.20 no longer pulls in
    r = run_cli(*args)
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, (r.returncode, r.stderr)
