"""The park-then-order construction (planning/ordered.py) and its use as PMMR's first seed."""
from __future__ import annotations

import numpy as np

from remp_robot.config import Config, load_config
from remp_robot.geometry.plan_check import check_plan
from remp_robot.model.plan import Plan
from remp_robot.planning.api import PlanOptions, plan_scene
from remp_robot.planning.clock import Budget
from remp_robot.planning.context import PlanningContext
from remp_robot.planning.lower_bound import action_lower_bound, feedback_sets
from remp_robot.planning.ordered import ordered_plan
from tests.planning.test_buffers import corridor_scene
from tests.planning.test_warm_start import fail_first


def _plan(scene, actions) -> Plan:
    return Plan(scene=scene.name, planner="ordered", solved=True, actions=actions, plan_time_s=0.0,
                robot_time_s=0.0, extra={})


def test_feedback_sets_come_smallest_first():
    # a 3-cycle 0 -> 1 -> 2 -> 0 and a node 3 on no cycle
    edges = [(0, 1), (1, 2), (2, 0)]
    assert feedback_sets([0, 1, 2, 3], edges) == [(0,), (1,), (2,)]
    two = feedback_sets([0, 1, 2, 3], edges, extra=1)
    assert two[:3] == [(0,), (1,), (2,)]
    assert set(two[3:]) == {(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)}
    assert feedback_sets([0, 1, 2, 3], edges, extra=1, limit=4) == [(0,), (1,), (2,), (0, 1)]
    assert feedback_sets([0, 1], []) == [()]  # no cycle: nothing to park


def test_a_swap_is_solved_at_the_lower_bound(swap_scene):
    ctx = PlanningContext(swap_scene, Config())
    actions = ordered_plan(ctx, swap_scene, np.random.default_rng(0), Budget.of("cpu", 10))
    assert actions is not None and len(actions) == action_lower_bound(swap_scene) == 3
    verdict = check_plan(swap_scene, _plan(swap_scene, actions))
    assert verdict.valid and verdict.reached_goal
    ids = [a.object_id for a in actions]
    assert ids[0] == ids[2] != ids[1]  # one parked, the other straight home, then the first


def test_an_object_at_its_goal_in_a_corridor_is_parked_and_brought_back():
    scene = corridor_scene()  # blk sits at its goal in the corridor box must cross
    ctx = PlanningContext(scene, load_config(None, ["push_path.search_time_s=1.0"]))
    actions = ordered_plan(ctx, scene, np.random.default_rng(0), Budget.of("cpu", 20))
    assert actions is not None
    verdict = check_plan(scene, _plan(scene, actions))
    assert verdict.valid and verdict.reached_goal
    ids = [a.object_id for a in actions]
    # blk leaves the corridor before box crosses it and comes back last; the push queries
    # of this narrow corridor (0.25 s each) find box's way in one or two moves by seed
    assert ids.count("blk") == 2 and ids[-1] == "blk" and ids.index("blk") < ids.index("box")
    assert len(actions) in (3, 4)  # the optimum is 3 (the bound, 1, counts only box)


def test_no_plan_once_the_budget_is_spent(swap_scene):
    ctx = PlanningContext(swap_scene, Config())
    assert ordered_plan(ctx, swap_scene, np.random.default_rng(0), Budget.of("cpu", 0.0)) is None


def test_pmmr_starts_from_it_and_skips_hbfs_at_the_bound(monkeypatch, swap_scene):
    seeds = fail_first(monkeypatch)  # would record every HBFS attempt
    plan = plan_scene(swap_scene, "pmmr", load_config(None, []), PlanOptions(seed=0, workers=1, budget_s=1.0))
    assert plan.solved and plan.n_actions == 3 and check_plan(swap_scene, plan).valid
    assert plan.extra["ordered_actions"] == 3 and plan.extra["warm_start_actions"] is None
    assert seeds == []


def test_without_it_pmmr_warm_starts_from_hbfs(monkeypatch, swap_scene):
    seeds = fail_first(monkeypatch, 0)  # records the attempts, fails none
    cfg = load_config(None, ["pmmr.ordered_start=false"])
    plan = plan_scene(swap_scene, "pmmr", cfg, PlanOptions(seed=0, workers=1, budget_s=1.0))
    assert plan.solved and plan.extra["ordered_actions"] is None and plan.extra["warm_start_actions"] == 3
    assert seeds == [0]


def test_the_second_pass_parks_at_sampled_poses_too(swap_scene):
    from remp_robot.planning.ordered import _Order

    ctx = PlanningContext(swap_scene, Config())
    state, goal = swap_scene.start_state, swap_scene.goal_state
    timer = Budget.of("cpu", 10).start()
    free = _Order(ctx, goal, [0, 1], [], np.random.default_rng(0), timer)._parking(state, 0, frozenset())
    both = _Order(ctx, goal, [0, 1], [], np.random.default_rng(0), timer, sampled=True)._parking(state, 0, frozenset())
    assert len(free) >= 1 and len(both) > len(free)
    assert np.allclose(both[:len(free)], free)  # the free-region poses come first
    assert ctx.model.valid_poses(state, 0, both).all()
