"""Merging a finished plan's needless moves (planning/refine.py)."""
import numpy as np

from remp_robot.config import Config
from remp_robot.geometry.plan_check import check_plan
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import Primitive
from remp_robot.planning.context import PlanningContext
from remp_robot.planning.refine import drop_needless_moves
from tests.conftest import make_scene, obj, rect


def _pick(oid, a, b) -> Action:
    return Action(oid, Primitive.PICK_PLACE, np.array([a, b], dtype=float), 1.0)


def _push(oid, a, b) -> Action:
    return Action(oid, Primitive.PUSH, np.array([a, b], dtype=float), 1.0)


def _verdict(scene, actions):
    return check_plan(scene, Plan(scene=scene.name, planner="t", solved=True, actions=actions,
                                  plan_time_s=0.0, robot_time_s=0.0))


def _shorten(scene, actions):
    assert _verdict(scene, actions).reached_goal  # the input itself is a valid solution
    out = drop_needless_moves(PlanningContext(scene, Config()), scene, actions, seed=0)
    verdict = _verdict(scene, out)
    assert verdict.valid and verdict.reached_goal, verdict.errors
    return out


def test_a_detour_through_a_parking_pose_becomes_one_move():
    scene = make_scene(
        obj("a", rect(0.10, 0.08), [0.15, 0.26, 0.0], [0.35, 0.26, 0.0]),
        obj("b", rect(0.10, 0.08), [0.60, 0.40, 0.0], [0.60, 0.12, 0.0]),
    )
    park = [0.15, 0.10, 0.5]
    plan = [_pick("a", [0.15, 0.26, 0.0], park), _pick("b", [0.60, 0.40, 0.0], [0.60, 0.12, 0.0]),
            _pick("a", park, [0.35, 0.26, 0.0])]
    out = _shorten(scene, plan)
    assert len(out) == 2
    a = next(x for x in out if x.object_id == "a")
    np.testing.assert_allclose(a.path[0], [0.15, 0.26, 0.0])
    np.testing.assert_allclose(a.end, [0.35, 0.26, 0.0])


def test_a_needed_buffer_move_of_a_swap_stays(swap_scene):
    a0, b0 = swap_scene.objects[0].start, swap_scene.objects[1].start
    park = [0.35, 0.45, 0.0]
    plan = [_pick("a", a0, park), _pick("b", b0, a0), _pick("a", park, b0)]
    out = _shorten(swap_scene, plan)
    assert [x.object_id for x in out] == ["a", "b", "a"]


def test_a_move_and_its_move_back_are_both_dropped():
    scene = make_scene(
        obj("a", rect(0.10, 0.08), [0.15, 0.26, 0.0], [0.15, 0.26, 0.0]),
        obj("b", rect(0.10, 0.08), [0.60, 0.40, 0.0], [0.60, 0.12, 0.0]),
    )
    plan = [_pick("a", [0.15, 0.26, 0.0], [0.30, 0.10, 0.0]), _pick("b", [0.60, 0.40, 0.0], [0.60, 0.12, 0.0]),
            _pick("a", [0.30, 0.10, 0.0], [0.15, 0.26, 0.0])]
    out = _shorten(scene, plan)
    assert [x.object_id for x in out] == ["b"]


def test_an_object_that_must_wait_elsewhere_is_not_merged_onto_a_later_path():
    """b is placed where a stood: a may not wait at its start, nor at its goal (b's start)."""
    scene = make_scene(
        obj("a", rect(0.10, 0.08), [0.20, 0.26, 0.0], [0.55, 0.26, 0.0]),
        obj("b", rect(0.10, 0.08), [0.55, 0.26, 0.0], [0.20, 0.26, 0.0]),
        obj("c", rect(0.10, 0.08), [0.40, 0.45, 0.0], [0.40, 0.45, 0.0]),
    )
    plan = [_pick("a", [0.20, 0.26, 0.0], [0.40, 0.08, 0.0]), _pick("b", [0.55, 0.26, 0.0], [0.20, 0.26, 0.0]),
            _pick("a", [0.40, 0.08, 0.0], [0.55, 0.26, 0.0])]
    assert len(_shorten(scene, plan)) == 3


def test_two_pushes_of_one_object_become_one_push_around_a_wall(wall_scene):
    box0, goal = wall_scene.objects[0].start, wall_scene.objects[0].goal
    # around the wall's top end in two straight pushes, then the merged move needs a path
    mid = [0.39, 0.47, 0.0]
    plan = [_push("box", box0, [0.12, 0.47, 0.0]), _push("box", [0.12, 0.47, 0.0], mid),
            _push("box", mid, [0.66, 0.47, 0.0]), _push("box", [0.66, 0.47, 0.0], goal)]
    out = _shorten(wall_scene, plan)
    assert len(out) == 1
    assert out[0].primitive is Primitive.PUSH and len(out[0].path) > 2  # around the wall, not through it


def test_a_window_is_done_again_with_one_move_per_object():
    # a is in b's way (b's goal is where a starts); the plan parks a, moves it on and
    # back: the window re-sequenced moves a once to its goal, then b.
    from remp_robot.planning.refine import _resequence, _states
    scene = make_scene(
        obj("a", rect(0.10, 0.08), [0.30, 0.26, 0.0], [0.55, 0.40, 0.0]),
        obj("b", rect(0.10, 0.08), [0.55, 0.12, 0.0], [0.30, 0.26, 0.0]),
    )
    plan = [_pick("a", [0.30, 0.26, 0.0], [0.15, 0.45, 0.0]), _pick("a", [0.15, 0.45, 0.0], [0.40, 0.45, 0.0]),
            _pick("b", [0.55, 0.12, 0.0], [0.30, 0.26, 0.0]), _pick("a", [0.40, 0.45, 0.0], [0.55, 0.40, 0.0])]
    assert _verdict(scene, plan).reached_goal
    ctx = PlanningContext(scene, Config())
    out, passes = plan, 0
    while (shorter := _resequence(ctx, scene, out, _states(scene, out, None), np.random.default_rng(0), None, [0])):
        out, passes = shorter, passes + 1
        assert _verdict(scene, out).valid and _verdict(scene, out).reached_goal
    assert [a.object_id for a in out] == ["a", "b"] and passes == 2  # [a, a, b] first, then [a, b, a]
