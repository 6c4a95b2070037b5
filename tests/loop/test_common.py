"""The kept-plan rule (``still_fits``) and snapping to the goal."""
from __future__ import annotations

import numpy as np

from tests.conftest import make_scene, obj, rect
from remp_robot.config import Config
from remp_robot.geometry.pose_error import goal_errors
from remp_robot.loop.common import snap_to_goal, still_fits
from remp_robot.model.plan import Action
from remp_robot.model.scene import Primitive

SCENE = make_scene(obj("a", rect(0.06, 0.06), [0.15, 0.15, 0.0], [0.60, 0.15, 0.0]),
                   obj("b", rect(0.06, 0.06), [0.15, 0.40, 0.0], [0.60, 0.40, 0.0]))
PLAN = [Action("a", Primitive.PICK_PLACE, np.array([[0.15, 0.15, 0.0], [0.60, 0.15, 0.0]])),
        Action("b", Primitive.PICK_PLACE, np.array([[0.15, 0.40, 0.0], [0.60, 0.40, 0.0]]))]


def at(**moves):
    state = SCENE.start_state.copy()
    for oid, pose in moves.items():
        state[SCENE.index(oid)] = pose
    return SCENE.with_start(state)


def test_within_the_tolerance_the_rest_is_kept_and_starts_where_the_object_is():
    here = at(a=[0.153, 0.148, 0.02])
    kept = still_fits(here, PLAN, Config())
    assert [a.object_id for a in kept] == ["a", "b"]
    assert np.allclose(kept[0].path[0], [0.153, 0.148, 0.02]) and np.allclose(kept[0].end, PLAN[0].end)
    assert np.allclose(kept[1].path, PLAN[1].path)  # b is where the plan expects it


def test_beyond_the_tolerance_or_when_the_rest_no_longer_works_it_is_dropped():
    assert still_fits(at(a=[0.16, 0.15, 0.0]), PLAN, Config()) == []          # 10 mm off
    assert still_fits(at(a=[0.15, 0.15, 0.1]), PLAN, Config()) == []          # 5.7 deg off
    assert still_fits(at(b=[0.60, 0.15, 0.0]), PLAN[:1], Config()) == []      # b now stands on a's goal
    assert still_fits(SCENE, PLAN[:1], Config()) == []                        # the rest leaves b short of its goal
    assert still_fits(SCENE, [], Config()) == []


def test_objects_within_tolerance_are_snapped_onto_their_goal_unless_that_touches_another():
    state = np.array([[0.602, 0.151, 0.01], [0.30, 0.40, 0.0]])
    snapped = snap_to_goal(SCENE, state, goal_errors(SCENE, state), Config())
    assert np.allclose(snapped[0], [0.60, 0.15, 0.0]) and np.allclose(snapped[1], state[1])
