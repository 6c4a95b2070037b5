"""Configuration-space maps: conservative ("no path" is never wrong) and useful."""
import math

import numpy as np
import pytest

from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.scene_rules import load_scene
from remp_robot.planning.cspace import CSpaceMaps
from tests.conftest import DATA, make_scene, obj, rect


def _gap_scene(gap: float):
    """A 6 cm box left of a wall with a vertical slot of width ``gap``; its goal is right."""
    top_h = (0.52 - gap) / 2
    return make_scene(
        obj("box", rect(0.06, 0.06), [0.15, 0.26, 0.0], [0.65, 0.26, 0.0], "push"),
        obj("top", rect(0.04, top_h), [0.39, 0.52 - top_h / 2, 0.0], [0.39, 0.52 - top_h / 2, 0.0], "push"),
        obj("bot", rect(0.04, top_h), [0.39, top_h / 2, 0.0], [0.39, top_h / 2, 0.0], "push"),
    )


@pytest.mark.parametrize("case", ["paper40-4.1.json", "paper40-8.5.json", "paper40-r.8.3.json"])
def test_a_pose_valid_for_the_planner_is_never_in_a_blocked_cell(case):
    scene = load_scene(DATA / case)
    planner = CollisionModel(scene, Rules.planner(0.004))
    maps = CSpaceMaps(planner)
    rng = np.random.default_rng(0)
    state = scene.start_state
    for i in range(scene.n):
        m = maps.get(state, i)
        poses = np.column_stack([rng.uniform(0, 0.78, 4000), rng.uniform(0, 0.52, 4000),
                                 rng.uniform(-math.pi, math.pi, 4000)])
        # plus poses near the object's own (many valid ones, close to neighbours)
        near = state[i] + rng.normal(0, [0.02, 0.02, 0.3], size=(2000, 3))
        poses = np.concatenate([poses, near, state[i][None]])
        valid = planner.valid_poses(state, i, poses)  # the planner's rules: margins kept
        blocked = m.blocked_many(poses)
        assert not (blocked & valid).any()
        assert all(blocked[k] == m.blocked(*poses[k]) for k in range(0, len(poses), 97))
        # and the map is not empty: it rejects most invalid poses
        assert blocked[~valid].mean() > 0.5


@pytest.mark.parametrize("case, zone", [("paper40-4.1.json", None), ("paper40-8.5.json", None),
                                        ("paper40-r.8.3.json", None), ("paper40-7.3.json", 0.02)])
def test_a_surely_valid_cell_holds_no_invalid_pose(case, zone):
    """Checked against the exact checker with the push planner's widest edge margin, at
    random poses and at poses crowding the object's neighbours; with an end zone, against
    the checker of a pose far from a push's ends (the full margin from every object)."""
    scene = load_scene(DATA / case)
    planner = CollisionModel(scene, Rules.planner(0.004, end_zone_m=zone))
    maps = CSpaceMaps(planner)
    rng = np.random.default_rng(1)
    state = scene.start_state
    far = np.array([10.0, 10.0, 0.0])  # a push's ends nowhere near any pose tested
    sure_total = valid_total = 0
    for i in range(scene.n):
        m = maps.get(state, i)
        exact = planner.point_checker(state, i, edge_margin_m=0.002, ends=(far, far))
        poses = np.column_stack([rng.uniform(0, 0.78, 3000), rng.uniform(0, 0.52, 3000),
                                 rng.uniform(-math.pi, math.pi, 3000)])
        near = state[rng.integers(0, scene.n, 2000)] + rng.normal(0, [0.05, 0.05, 1.0], size=(2000, 3))
        for x, y, t in np.concatenate([poses, near]):
            ok = exact(x, y, t)
            sure = m.surely_valid(x, y, t)
            assert ok or not sure, (i, x, y, t)
            sure_total += sure
            valid_total += ok
    assert sure_total > 0.2 * valid_total  # and it answers a good part of the valid poses


def test_slot_narrower_than_the_box_is_proved_impassable():
    scene = _gap_scene(0.045)  # the 6 cm box's narrowest width is 6 cm
    maps = CSpaceMaps(CollisionModel(scene, Rules.planner(0.004)))
    m = maps.get(scene.start_state, 0)
    assert not m.reachable(scene.start_state[0], scene.goal_state[0])
    # but a pose on the same side stays reachable
    assert m.reachable(scene.start_state[0], [0.15, 0.10, 1.0])


def test_slot_just_wide_enough_is_not_called_impassable():
    scene = _gap_scene(0.075)  # 1.5 cm of play
    maps = CSpaceMaps(CollisionModel(scene, Rules.planner(0.004)))
    m = maps.get(scene.start_state, 0)
    assert m.reachable(scene.start_state[0], scene.goal_state[0])


def test_maps_are_cached_per_state_of_the_others():
    scene = _gap_scene(0.045)
    maps = CSpaceMaps(CollisionModel(scene, Rules.planner(0.004)))
    state = scene.start_state
    m = maps.get(state, 0)
    moved_self = state.copy()
    moved_self[0] = [0.2, 0.3, 0.5]
    assert maps.get(moved_self, 0) is m and maps.cached(moved_self, 0) is m  # its own pose does not matter
    moved_other = state.copy()
    moved_other[1, 0] += 0.01
    assert maps.cached(moved_other, 0) is None
    assert maps.built == 1
