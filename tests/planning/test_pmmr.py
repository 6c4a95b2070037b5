import math
import time

import numpy as np
import pytest

from remp_robot.config import load_config
from remp_robot.geometry.plan_check import check_plan
from remp_robot.planning.api import Mode, PlanOptions, plan_scene
from remp_robot.planning.parallel import JobPool
from remp_robot.planning.pmmr.reward import (object_rewards, random_action_probability, returned_reward,
                                             state_reward)
from remp_robot.planning.pmmr.search import Search
from remp_robot.planning.pmmr.tree import Node, add_virtual, backup, ucb
from tests.conftest import make_scene, obj, rect

PURE = ["pmmr.warm_start=none", "pmmr.ordered_start=false"]  # the paper's PMMR: no warm start


def three_objects():
    """A pushes into b's start, b into a's start (a swap), c straight to goal."""
    return make_scene(
        obj("a", rect(0.10, 0.08), [0.20, 0.26, 0.0], [0.40, 0.26, 0.0], "pick_place"),
        obj("b", rect(0.10, 0.08), [0.40, 0.26, 0.0], [0.20, 0.26, 0.0], "push"),
        obj("c", rect(0.06, 0.06), [0.65, 0.10, 0.0], [0.65, 0.40, 0.0], "pick_place"),
    )


def test_reward_matches_hand_computed_values():
    cfg = load_config().pmmr
    pushed = np.array([False, True, False])
    per = object_rewards(pushed, cfg)
    assert per.tolist() == pytest.approx([0.7, 0.77, 0.7])
    # two objects at goal (one pushed), cost 0.6, base 0.7: 0.7 + 0.77 - 0.6 - 0.7
    at = np.array([True, True, False])
    assert state_reward(at, per, 0.6, 0.7, cfg) == pytest.approx(0.17)
    # everything at goal: R_g = 2 * 0.7 * 3 = 4.2
    assert state_reward(np.ones(3, bool), per, 1.0, 0.7, cfg) == pytest.approx(4.2 - 1.0 - 0.7)
    # never negative
    assert state_reward(np.zeros(3, bool), per, 0.3, 0.7, cfg) == 0.0
    # returned reward: max(0.5 * max(0.4, 0.1), 0.1) * 0.9^3
    assert returned_reward([0.4, 0.1, 0.1], 3, cfg) == pytest.approx(0.2 * 0.9 ** 3)
    assert returned_reward([0.1, 2.0], 2, cfg) == pytest.approx(2.0 * 0.81)


def test_random_action_probability_schedule():
    assert random_action_probability(0) == 0.2
    assert random_action_probability(1) == 0.2
    assert random_action_probability(5) == pytest.approx(-0.106 + 1.155 - 0.325)
    assert random_action_probability(9) > random_action_probability(3)


def test_virtual_loss_is_counted_and_released():
    state = np.zeros((1, 3))
    root = Node(state, np.array([False]), 0, 0.0)
    a = Node(state, np.array([False]), 1, 0.0, parent=root)
    b = Node(state, np.array([False]), 1, 0.0, parent=root)
    root.children = [a, b]
    for n, r in ((a, 1.0), (b, 1.0)):
        add_virtual([root, n])
        backup([root, n], r, k=100)
    assert ucb(a, root, 1.5) == pytest.approx(ucb(b, root, 1.5))
    add_virtual([root, a])  # a selected, its simulation in flight
    assert (root.virtual, a.virtual, b.virtual) == (1, 1, 0)
    assert ucb(a, root, 1.5) < ucb(b, root, 1.5)  # the pending visit discourages a second pick
    backup([root, a], 0.5, k=100)
    assert (root.virtual, a.virtual) == (0, 0)
    assert (root.visits, a.visits) == (3, 2)
    assert a.q() == pytest.approx(0.75)


def test_top_k_keeps_the_best_rewards():
    n = Node(np.zeros((1, 3)), np.array([False]), 0, 0.0)
    for r in [0.1, 0.9, 0.5, 0.3, 0.7]:
        n.record(r, k=3)
    assert sorted(n.top) == [0.5, 0.7, 0.9]
    assert n.q() == pytest.approx(0.7)


def test_search_tree_releases_every_virtual_visit():
    scene = three_objects()
    cfg = load_config(None, PURE + ["pmmr.solution_visits=100000", "pmmr.stop_at_lower_bound=false"])
    with JobPool(scene, cfg, 1) as pool:
        search = Search(pool.ctx, pool, np.random.default_rng(0), scene.start_state)
        stats = search.run(budget_s=2.0)
        assert stats.simulations > 0
        stack, total = [search.root], 0
        while stack:
            n = stack.pop()
            assert n.virtual == 0
            assert not n.terminal or not n.children  # goal states are leaves
            total += 1
            stack.extend(n.children)
        assert total > 1 and search.root.visits >= stats.simulations - stats.failed_children
        # goal flag from the node's own state (not its parent's)
        for c in search.root.children:
            assert np.array_equal(c.at_goal, pool.ctx.model.at_goal_mask(c.state))


@pytest.mark.parametrize("mode", [Mode.RECEDING, Mode.ONCE])
def test_pmmr_solves_a_small_case_in_both_modes(mode):
    scene = three_objects()
    cfg = load_config(None, PURE)
    plan = plan_scene(scene, "pmmr", cfg, PlanOptions(seed=3, workers=1, budget_s=3.0, mode=mode))
    verdict = check_plan(scene, plan)
    assert verdict.valid and plan.solved and verdict.reached_goal
    assert plan.n_actions >= 4  # the lower bound: 3 objects + 1 for the swap
    assert plan.extra["mode"] == mode.value


def test_pmmr_with_two_workers_and_warm_start(swap_scene):
    plan = plan_scene(swap_scene, "pmmr", load_config(), PlanOptions(seed=1, workers=2, budget_s=2.0))
    assert plan.solved and check_plan(swap_scene, plan).valid
    assert plan.n_actions == 3


def test_a_run_never_exceeds_its_time_bound():
    # the box's goal overlaps the goal of "n" (the walls can be pushed aside, so a walled-in
    # box alone is solvable): no plan exists, so the search runs until the bound
    walls = [
        obj("n", rect(0.30, 0.04), [0.39, 0.40, 0], [0.39, 0.40, 0], "push"),
        obj("s", rect(0.30, 0.04), [0.39, 0.12, 0], [0.39, 0.12, 0], "push"),
        obj("w", rect(0.04, 0.24), [0.26, 0.26, 0], [0.26, 0.26, 0], "push"),
        obj("e", rect(0.04, 0.24), [0.52, 0.26, 0], [0.52, 0.26, 0], "push"),
    ]
    scene = make_scene(obj("box", rect(0.08, 0.08), [0.39, 0.26, 0], [0.39, 0.44, 0], "push"), *walls)
    cfg = load_config(None, PURE)
    t = time.monotonic()
    plan = plan_scene(scene, "pmmr", cfg, PlanOptions(seed=0, workers=1, budget_s=1.0, time_limit_s=3.0))
    elapsed = time.monotonic() - t
    assert not plan.solved and plan.extra["status"] in ("time_limit", "max_actions", "no_action")
    # the bound plus one in-flight simulation (a push-path query is bounded by 0.3 s) and the final check
    assert elapsed < 3.0 + 2.0
    assert check_plan(scene, plan).valid


def test_reproducible_with_one_worker_when_stopped_by_counts():
    scene = three_objects()
    cfg = load_config(None, PURE + ["pmmr.max_root_visits=25"])
    opts = PlanOptions(seed=5, workers=1, budget_s=60.0, mode=Mode.RECEDING)
    a = plan_scene(scene, "pmmr", cfg, opts)
    b = plan_scene(scene, "pmmr", cfg, opts)
    assert [x.object_id for x in a.actions] == [x.object_id for x in b.actions]
    assert all(np.allclose(x.path, y.path) for x, y in zip(a.actions, b.actions))
    assert all(math.isfinite(x.cost) for x in a.actions)


def test_injected_solution_is_followed_and_kept_across_commits(swap_scene):
    cfg = load_config(None, PURE)
    hbfs_plan = plan_scene(swap_scene, "hbfs", cfg, PlanOptions(seed=0, workers=1))
    assert hbfs_plan.solved
    with JobPool(swap_scene, cfg, 1) as pool:
        search = Search(pool.ctx, pool, np.random.default_rng(0), swap_scene.start_state)
        search.inject(hbfs_plan.actions)
        assert search.best is not None and len(search.best.actions) == hbfs_plan.n_actions
        assert search.root.visits == 1 and search.root.virtual == 0
        first = search.solution_child()
        assert first.action is hbfs_plan.actions[0]
        search.commit(first)
        assert search.root is first and search.root.depth == 0 and search.root.cost == 0
        assert len(search.best.actions) == hbfs_plan.n_actions - 1
        assert search.best.actions[0] is hbfs_plan.actions[1]


@pytest.mark.parametrize("stale, decisions", [(1, 1), (0, 3)])
def test_a_solution_no_decision_shortens_is_committed_whole(monkeypatch, swap_scene, stale, decisions):
    # With a lower bound of 0 (and no corridor bound) no solution is ever "at the bound", so
    # only the stale rule ends the search early: the first decision does not shorten the
    # warm start's 3 actions.
    from types import SimpleNamespace
    from remp_robot.planning.pmmr import search as search_module
    monkeypatch.setattr(search_module, "dependency_graph", lambda scene, state: SimpleNamespace(lower_bound=0))
    cfg = load_config(None, [f"pmmr.commit_when_stale={stale}", "planning.corridor_bound=false"])
    plan = plan_scene(swap_scene, "pmmr", cfg, PlanOptions(seed=0, workers=1, budget_s=0.3))
    assert plan.solved and plan.n_actions == 3 and check_plan(swap_scene, plan).valid
    assert [d["best_actions"] for d in plan.extra["decisions"]] == [3] * decisions
