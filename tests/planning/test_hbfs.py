import json
import subprocess
import sys

import numpy as np

from remp_robot.config import Config, load_config
from remp_robot.geometry.plan_check import check_plan
from remp_robot.model.io import plan_from_dict, plan_to_dict, read_plan
from remp_robot.planning.api import PlanOptions, plan_scene
from remp_robot.planning.context import PlanningContext
from remp_robot.planning.clock import Budget, ClockKind
from remp_robot.planning.hbfs import decide
from tests.conftest import DATA


def test_hbfs_solves_a_swap_with_three_actions(swap_scene):
    plan = plan_scene(swap_scene, "hbfs", Config(), PlanOptions(seed=1, workers=1))
    verdict = check_plan(swap_scene, plan)
    assert plan.solved and verdict.valid and verdict.reached_goal
    assert plan.n_actions == 3  # the lower bound: 2 objects + 1 to break the cycle
    assert plan.robot_time_s > 0 and plan.plan_time_s > 0


def test_tier_one_moves_straight_to_a_free_goal(wall_scene):
    # a push around the wall: give RRT-Connect time enough on a loaded machine
    ctx = PlanningContext(wall_scene, load_config(None, ["push_path.search_time_s=3"]))
    cands = decide(ctx, wall_scene.start_state, np.random.default_rng(0), Budget(ClockKind.CPU))  # no bound
    assert cands and cands[0].tier == 1
    a = cands[0].action
    assert a.object_id == "box" and a.primitive.value == "push"
    assert np.allclose(a.end, wall_scene.goal_state[0])


def test_tier_two_moves_a_blocker_off_the_goal(swap_scene):
    ctx = PlanningContext(swap_scene, Config())
    cands = decide(ctx, swap_scene.start_state, np.random.default_rng(0), Budget(ClockKind.CPU))  # no bound
    assert cands and cands[0].tier == 2
    moved = swap_scene.index(cands[0].action.object_id)
    other = 1 - moved
    state = swap_scene.start_state.copy()
    state[moved] = cands[0].action.end
    assert ctx.model.goal_blockers(state, other) == []


def test_tier_two_handles_pure_rotation_blockers():
    # b only needs to turn at its place, but in doing so... its turned footprint frees a's goal.
    from tests.conftest import make_scene, obj, rect
    scene = make_scene(
        obj("a", rect(0.06, 0.06), [0.10, 0.10, 0.0], [0.39, 0.36, 0.0], "pick_place"),
        obj("b", rect(0.30, 0.06), [0.39, 0.26, np.pi / 2], [0.39, 0.26, 0.0], "pick_place"),
    )
    plan = plan_scene(scene, "hbfs", Config(), PlanOptions(seed=0, workers=1))
    assert plan.solved and check_plan(scene, plan).valid
    assert plan.n_actions == 2


def test_hbfs_on_a_paper_case_in_parallel():
    from remp_robot.geometry.scene_rules import load_scene
    scene = load_scene(DATA / "paper40-4.1.json")
    plan = plan_scene(scene, "hbfs", Config(), PlanOptions(seed=2, workers=2))
    verdict = check_plan(scene, plan)
    assert verdict.valid and plan.solved and verdict.reached_goal
    assert plan.extra["workers"] == 2
    back = plan_from_dict(json.loads(json.dumps(plan_to_dict(plan))))
    assert check_plan(scene, back).reached_goal  # still at goal after 1e-6 rounding


def test_plan_cli_is_reproducible_with_one_worker(tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"p{k}.json"
        r = subprocess.run([sys.executable, "-m", "remp_robot.cli.main", "plan", str(DATA / "scene-5.1.json"),
                            "--planner", "hbfs", "--seed", "4", "--workers", "1", "-o", str(out), "--json"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode in (0, 1), r.stderr
        payload = json.loads(r.stdout)
        assert {"solved", "actions", "plan_time_s", "robot_time_s"} <= payload.keys()
        outs.append(read_plan(out))
    a, b = outs
    assert [x.object_id for x in a.actions] == [x.object_id for x in b.actions]
    assert all(np.allclose(x.path, y.path) for x, y in zip(a.actions, b.actions))


def test_plan_cli_rejects_bad_input(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "remp-scene/1", "workspace": {"width": 0.78, "depth": 0.52}, "objects": '
                   '[{"id": "a", "polygon": [[0,0],[0.1,0.1],[0.1,0],[0,0.1]], "height": 0.05, '
                   '"primitive": "push", "start": [0.2,0.2,0], "goal": [0.3,0.3,0]}]}')
    r = subprocess.run([sys.executable, "-m", "remp_robot.cli.main", "plan", str(bad), "--json"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert "bad.json" in r.stderr and "'a'" in r.stderr and "self-crossing" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([sys.executable, "-m", "remp_robot.cli.main", "plan", str(DATA / "scene-5.1.json"),
                        "--planner", "nope"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "'nope' is not one of 'hbfs', 'pmmr'" in r.stderr  # the planners as choices
    assert len(r.stderr.strip().splitlines()) == 1


def test_tier_one_keeps_a_waiting_push_corridor_clear():
    # The box's goal is taken by a, a's goal by b, and b's goal lies in the only corridor
    # to the box's goal.  Putting b at its goal first (a free tier-1 move) closes the
    # corridor for good: b must leave again and come back (5 actions).  Tier 1 holds that
    # move back while the box waits (hold_waiting: a retry's policy), so a steps aside
    # first and the plan takes 4.
    from tests.conftest import make_scene, obj, rect
    from remp_robot.planning.hbfs import run_hbfs
    scene = make_scene(
        obj("box", rect(0.08, 0.08), [0.07, 0.26, 0.0], [0.71, 0.26, 0.0], "push"),
        obj("top", rect(0.38, 0.20), [0.40, 0.415, 0.0], [0.40, 0.415, 0.0], "push"),
        obj("bot", rect(0.38, 0.20), [0.40, 0.105, 0.0], [0.40, 0.105, 0.0], "push"),
        obj("a", rect(0.06, 0.06), [0.71, 0.26, 0.0], [0.70, 0.45, 0.0]),
        obj("b", rect(0.06, 0.06), [0.70, 0.45, 0.0], [0.40, 0.26, 0.0]),
    )
    for seed in (0, 1):
        plan = run_hbfs(scene, Config(), PlanOptions(seed=seed, workers=1), hold_waiting=True)
        verdict = check_plan(scene, plan)
        assert plan.solved and verdict.valid and verdict.reached_goal
        assert plan.n_actions == 4
        assert plan.actions[0].object_id != "b"
    unmerged = load_config(None, ["planning.merge_moves=false"])  # the policy's own plan (merged: 4)
    plain = run_hbfs(scene, unmerged, PlanOptions(seed=0, workers=1))  # the first attempt's policy
    assert plain.solved and plain.n_actions == 5 and plain.actions[0].object_id == "b"
    merged = run_hbfs(scene, Config(), PlanOptions(seed=0, workers=1))
    assert merged.n_actions == 4 and merged.extra["merged_actions"] == 1 and check_plan(scene, merged).valid


def test_a_run_that_cannot_finish_within_max_actions_stops_at_once(swap_scene):
    # the swap needs 3 actions (its lower bound): with 2 allowed no continuation solves,
    # so the attempt ends before spending any search on it
    from remp_robot.planning.hbfs import run_hbfs
    plan = run_hbfs(swap_scene, Config(), PlanOptions(seed=0, workers=1, max_actions=2))
    assert not plan.solved and plan.n_actions == 0 and plan.extra["status"] == "bound"
    plan = run_hbfs(swap_scene, Config(), PlanOptions(seed=0, workers=1, max_actions=3))
    assert plan.solved and plan.n_actions == 3
