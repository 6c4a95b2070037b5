import math

import numpy as np
import pytest

from remp_robot.geometry.collision import CollisionModel, Rules, symmetry_angles
from tests.conftest import make_scene, obj, rect


def two_boxes(gap_m: float, margin: float = 0.004):
    # a at x=0.2 (half-width 0.05), b placed so that the gap between them is gap_m
    scene = make_scene(
        obj("a", rect(0.10, 0.10), [0.20, 0.20, 0], [0.20, 0.40, 0]),
        obj("b", rect(0.10, 0.10), [0.30 + gap_m, 0.20, 0], [0.60, 0.40, 0]),
    )
    return scene, CollisionModel(scene, Rules.planner(margin))


def test_margin_is_kept_between_objects():
    scene, m = two_boxes(0.05)
    state = scene.start_state
    # b 3 mm from a: inside the 4 mm margin -> conflict; 5 mm -> free; formats rules allow both
    near = np.array([[0.303 + 0.05, 0.20, 0.0]])
    ok = np.array([[0.305 + 0.05, 0.20, 0.0]])
    state2 = state.copy()
    assert not m.valid_poses(state2, 1, near - [0.05, 0, 0])[0]
    assert m.valid_poses(state2, 1, ok - [0.05, 0, 0])[0]
    fm = CollisionModel(scene, Rules.formats())
    assert fm.valid_poses(state2, 1, near - [0.05, 0, 0])[0]


def test_touching_is_allowed_but_overlap_is_not_under_format_rules():
    scene, _ = two_boxes(0.05)
    fm = CollisionModel(scene, Rules.formats())
    state = scene.start_state
    assert fm.valid_poses(state, 1, [[0.30, 0.20, 0.0]])[0]  # edges touch exactly
    assert not fm.valid_poses(state, 1, [[0.299, 0.20, 0.0]])[0]  # 1 mm overlap


def test_pair_margin_shrinks_where_start_or_goal_are_closer_than_margin():
    scene, m = two_boxes(0.001)  # start gap 1 mm < 4 mm margin
    assert m.pair_margin[0, 1] == pytest.approx(0.0009, abs=1e-6)
    assert m.state_conflicts(scene.start_state) == []
    assert m.state_conflicts(scene.goal_state) == []
    _, wide = two_boxes(0.05)
    assert wide.pair_margin[0, 1] == pytest.approx(0.004)


def test_workspace_containment_and_table_edge():
    scene, m = two_boxes(0.05)
    assert m.inside(0, [[0.05, 0.05, 0.0]])[0]
    assert not m.inside(0, [[0.049, 0.2, 0.0]])[0]
    assert not m.inside(0, [[0.05, 0.05, math.pi / 4]])[0]  # the corner sticks out when turned


def test_point_checker_agrees_with_vectorised_test():
    scene = make_scene(
        obj("a", rect(0.12, 0.06), [0.2, 0.2, 0.3], [0.6, 0.3, 0]),
        obj("b", [[0, 0], [0.1, 0], [0.1, 0.03], [0.03, 0.03], [0.03, 0.1], [0, 0.1]], [0.4, 0.3, 1.0], [0.1, 0.1, 0]),
        obj("c", rect(0.05, 0.05), [0.6, 0.1, 0.0], [0.2, 0.4, 0]),
    )
    rng = np.random.default_rng(1)
    for rules in (Rules.planner(0.004), Rules.formats()):
        m = CollisionModel(scene, rules)
        state = scene.start_state
        for i in range(scene.n):
            poses = rng.uniform([0, 0, -4], [0.78, 0.52, 4], size=(400, 3))
            check = m.point_checker(state, i)
            assert np.array_equal(m.valid_poses(state, i, poses), [check(*p) for p in poses])


def test_concave_object_is_tested_as_concave():
    # An L-shape: a small box inside its notch does not collide; its convex hull would.
    ell = [[0, 0], [0.2, 0], [0.2, 0.05], [0.05, 0.05], [0.05, 0.2], [0, 0.2]]
    scene = make_scene(
        obj("L", ell, [0.1, 0.1, 0.0], [0.1, 0.1, 0.0]),
        obj("s", rect(0.04, 0.04), [0.6, 0.4, 0.0], [0.6, 0.4, 0.0]),
    )
    m = CollisionModel(scene, Rules.planner(0.004))
    notch = [[0.1 + 0.12, 0.1 + 0.12, 0.0]]
    assert m.valid_poses(scene.start_state, 1, notch)[0]


def test_symmetry_and_equivalent_goal():
    assert symmetry_angles(rect(0.2, 0.1)) == pytest.approx((math.pi,))
    assert len(symmetry_angles(rect(0.1, 0.1))) == 3  # quarter turns
    ell = np.array([[0, 0], [0.2, 0], [0.2, 0.05], [0.05, 0.05], [0.05, 0.2], [0, 0.2]])
    assert symmetry_angles(ell) == ()
    scene = make_scene(obj("a", rect(0.2, 0.1), [0.3, 0.2, 3.0], [0.5, 0.3, 0.1]))
    m = CollisionModel(scene, Rules.planner(0.004))
    g = m.nearest_goal(0, scene.start_state[0])
    assert abs(math.remainder(g[2] - 3.0, 2 * math.pi)) < abs(math.remainder(0.1 - 3.0, 2 * math.pi))
    assert m.at_goal(0, g)
    assert not m.at_goal(0, [0.5, 0.3, 0.1 + math.pi / 2])


def test_pair_margin_covers_mixed_start_goal_states():
    # a's goal sits 1 mm from b's start: "a at goal, b still at start" must be valid
    scene = make_scene(
        obj("a", rect(0.10, 0.10), [0.10, 0.10, 0], [0.20, 0.40, 0]),
        obj("b", rect(0.10, 0.10), [0.301, 0.40, 0], [0.60, 0.10, 0]),
    )
    m = CollisionModel(scene, Rules.planner(0.004))
    assert m.pair_margin[0, 1] == pytest.approx(0.0009, abs=1e-6)
    mixed = np.array([scene.goal_state[0], scene.start_state[1]])
    assert m.state_conflicts(mixed) == []


def test_pair_margin_ignores_overlapping_start_goal_pairs():
    # a's goal overlaps b's start (a dependency): that mix never exists, keep the full margin
    scene = make_scene(
        obj("a", rect(0.10, 0.10), [0.10, 0.10, 0], [0.40, 0.40, 0]),
        obj("b", rect(0.10, 0.10), [0.42, 0.40, 0], [0.60, 0.10, 0]),
    )
    m = CollisionModel(scene, Rules.planner(0.004))
    assert m.pair_margin[0, 1] == pytest.approx(0.004)


def _slide_scene(gap_m: float = 0.001):
    """``a`` starts ``gap_m`` above ``b`` (a pair tighter than the margin) and is pushed
    to the right, clear of ``b``; sliding along ``b``'s top would pass it ``gap_m`` close."""
    scene = make_scene(
        obj("a", rect(0.10, 0.10), [0.30, 0.40 + gap_m, 0], [0.60, 0.40 + gap_m, 0], "push"),
        obj("b", rect(0.10, 0.10), [0.30, 0.30, 0], [0.30, 0.30, 0]),
    )
    return scene, CollisionModel(scene, Rules.planner(0.004, end_zone_m=0.02))


def test_a_tight_pair_keeps_the_full_margin_away_from_the_push_ends():
    scene, m = _slide_scene()
    state, a0, a1 = scene.start_state, scene.start_state[0], scene.goal_state[0]
    assert m.pair_margin[0, 1] < 0.001  # the case sets them 1 mm apart
    slide = np.array([a0, a1])
    floor = m.pass_floor(0, np.array([a0, a0 + [0.01, 0, 0], a0 + [0.05, 0, 0], a0 + [0, 0, 0.3], a1]), a0, a1)
    assert floor.tolist() == [0.0, 0.0, 0.004, 0.004, 0.0]  # 1 cm away: near the start; 5 cm or a turn: not
    assert not m.path_valid(state, 0, slide)  # slides 1 mm along b for 10 cm
    assert m.path_conflicts(state, 0, slide) == {1}
    up_over = np.array([a0, a0 + [0, 0.006, 0], a1 + [0, 0.006, 0], a1])  # off b first, then along
    assert m.path_valid(state, 0, up_over)
    # without an end zone (and under the formats' rules) the slide is allowed, as before
    assert CollisionModel(scene, Rules.planner(0.004)).path_valid(state, 0, slide)
    assert CollisionModel(scene, Rules.formats()).path_valid(state, 0, slide)


def test_the_point_checker_keeps_the_end_zone_as_the_vectorised_test():
    scene, m = _slide_scene()
    state, a0, a1 = scene.start_state, scene.start_state[0], scene.goal_state[0]
    rng = np.random.default_rng(4)
    poses = np.concatenate([a0 + rng.normal(0, [0.04, 0.004, 0.1], size=(600, 3)),
                            rng.uniform([0, 0, -4], [0.78, 0.52, 4], size=(200, 3))])
    check = m.point_checker(state, 0, ends=(a0, a1))
    want = m.valid_poses(state, 0, poses, floor_m=m.pass_floor(0, poses, a0, a1))
    assert np.array_equal(want, [check(*p) for p in poses])
    assert want.any() and not want.all()
    near_only = m.valid_poses(state, 0, poses)
    assert (near_only & ~want).any()  # some poses valid only under the pair margin: it bites
