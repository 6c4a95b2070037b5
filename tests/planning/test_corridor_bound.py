"""The corridor bound: a lower bound on a plan's actions that counts push corridors,
proved by an exact search of a relaxed problem (no plan has fewer actions)."""
from __future__ import annotations

from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.model.io import read_plan
from remp_robot.planning.corridor_bound import corridor_bound
from remp_robot.planning.lower_bound import action_lower_bound
from tests.conftest import DATA, make_scene, obj, rect

PLANNER = Rules.planner(0.004, 0.02)


def walled(wall_depth: float, wall_primitive: str = "pick_place"):
    """A box pushed from the left of the table to the right past a wall that stays where
    it is (its start is its goal); the wall spans ``wall_depth`` of the 0.52 m table."""
    return make_scene(
        obj("box", rect(0.08, 0.08), [0.12, 0.40, 0.0], [0.66, 0.40, 0.0], "push"),
        obj("wall", rect(0.04, wall_depth), [0.39, wall_depth / 2, 0.0], [0.39, wall_depth / 2, 0.0], wall_primitive),
    )


def test_a_wall_across_the_table_costs_moving_it_away_and_back():
    scene = walled(0.52)
    assert action_lower_bound(scene) == 1  # the box's goal covers no start
    b = corridor_bound(CollisionModel(scene, PLANNER))
    # the wall away, the box across, the wall back: no plan of two actions; the witness may
    # be either object (a box pushed three times is not followed by the relaxation)
    assert b.bound == 3 and not b.stopped and len(b.moved_twice) == 1


def test_a_gap_in_the_wall_leaves_the_bound_alone():
    scene = walled(0.30)  # 0.22 m open above the wall: the box passes
    b = corridor_bound(CollisionModel(scene, PLANNER))
    assert b.bound == 1 and b.moved_twice == () and b.order == (0,)


def test_a_pushed_object_in_a_closed_pocket_cannot_be_pushed_out_and_back_in():
    # The box starts in the left pocket, its goal is in the right one; a pushed wall
    # blocks the way and must itself reach a goal that closes the other pocket.
    scene = make_scene(
        obj("box", rect(0.08, 0.08), [0.12, 0.40, 0.0], [0.66, 0.40, 0.0], "push"),
        obj("wall", rect(0.04, 0.52), [0.39, 0.26, 0.0], [0.39, 0.26, 0.0], "push"),
        obj("cup", rect(0.06, 0.06), [0.12, 0.10, 0.0], [0.66, 0.10, 0.0]),
    )
    b = corridor_bound(CollisionModel(scene, PLANNER))
    # The cup is picked over the wall; the box is pushed, so the wall has to go (2).
    assert b.bound == 4


def test_up_to_stops_at_a_known_plans_length():
    scene = walled(0.52)
    b = corridor_bound(CollisionModel(scene, PLANNER), up_to=2)
    assert b.bound == 2 and b.stopped == "up_to" and b.moved_twice is None


def test_never_above_what_a_valid_plan_takes_from_any_of_its_states():
    scene = load_scene(DATA / "scene-5.1.json")
    plan = read_plan(DATA / "plan-5.1.json")
    model = CollisionModel(scene, Rules.formats())  # every valid plan keeps the formats' rules
    assert corridor_bound(model).bound >= action_lower_bound(scene)
    state = scene.start_state.copy()
    for k, action in enumerate(plan.actions):
        b = corridor_bound(model, state)
        assert b.bound <= len(plan.actions) - k, (k, b)
        state[scene.index(action.object_id)] = action.end
    assert corridor_bound(model, state).bound == 0


def test_it_agrees_with_the_dependency_bound_where_no_push_needs_a_corridor():
    # Pick-n-place only: the relaxation's orders are those of the dependency graph.
    scene = make_scene(
        obj("a", rect(0.10, 0.08), [0.20, 0.26, 0.0], [0.45, 0.26, 0.0]),
        obj("b", rect(0.10, 0.08), [0.45, 0.26, 0.0], [0.65, 0.26, 0.0]),
        obj("c", rect(0.10, 0.08), [0.65, 0.26, 0.0], [0.20, 0.26, 0.0]),
    )
    b = corridor_bound(CollisionModel(scene, PLANNER))
    assert b.bound == action_lower_bound(scene) == 4 and len(b.moved_twice) == 1
    assert sorted(b.order) == sorted(set(range(3)) - set(b.moved_twice))  # picked: not listed
    assert not scene.pushed_mask.any()


def gated():
    """A box pushed through the one gap of a wall; a block stands in the gap and its goal,
    a centimetre off, is in the gap too: the block must leave, let the box through and
    come back (3 actions), one more than the lower bound (2: no goal covers a start)."""
    return make_scene(
        obj("box", rect(0.08, 0.08), [0.12, 0.44, 0.0], [0.66, 0.44, 0.0], "push"),
        obj("wall", rect(0.04, 0.36), [0.39, 0.18, 0.0], [0.39, 0.18, 0.0], "push"),
        obj("block", rect(0.06, 0.14), [0.39, 0.44, 0.0], [0.39, 0.45, 0.0]),
    )


def test_a_block_in_the_gap_costs_one_action_above_the_lower_bound():
    scene = gated()
    b = corridor_bound(CollisionModel(scene, PLANNER))
    assert action_lower_bound(scene) == 2 and b.bound == 3 and b.moved_twice == (2,)


def test_pmmr_stops_at_the_corridor_bound_and_searches_on_without_it():
    from remp_robot.config import load_config
    from remp_robot.geometry.plan_check import check_plan
    from remp_robot.planning.api import PlanOptions, plan_scene

    scene = gated()
    stops = {}
    for on in (True, False):
        cfg = load_config(None, [f"planning.corridor_bound={str(on).lower()}", "pmmr.warm_start=none"])
        plan = plan_scene(scene, "pmmr", cfg, PlanOptions(seed=0, workers=1, budget_s=1.0))
        assert plan.solved and plan.n_actions == 3 and check_plan(scene, plan).valid
        stops[on] = [d["stop"] for d in plan.extra["decisions"]]
    assert stops[True] == ["lower_bound"]  # the first decision: 3 actions is proved shortest
    assert "lower_bound" not in stops[False]
