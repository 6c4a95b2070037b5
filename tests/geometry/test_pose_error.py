"""Goal errors up to the turns an outline cannot show (the loop benchmark's judge)."""
from __future__ import annotations

import math

import numpy as np
import shapely

from remp_robot.geometry.pose_error import goal_errors, goal_errors_up_to_turns, turn_ambiguities
from tests.conftest import make_scene, obj, rect


def _near_box():
    poly = rect(0.10, 0.06)
    poly[2] += [0.001, 0.001]  # one corner out by 1.4 mm: a half turn moves the outline by about that
    return poly


def _turned_about_centroid(poly, pose, turn):
    c = np.asarray(shapely.Polygon(poly).centroid.coords[0])

    def rot(t):
        return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    centre = rot(pose[2]) @ c + pose[:2]
    th = pose[2] + turn
    return np.array([*(centre - rot(th) @ c), th])


def test_turns_that_leave_the_outline_within_the_tolerance():
    assert np.allclose(turn_ambiguities(_near_box(), 0.002), [math.pi])
    assert turn_ambiguities(_near_box(), 0.0005) == ()
    assert np.allclose(turn_ambiguities(rect(0.05, 0.05), 1e-6), [math.pi / 2, math.pi, 3 * math.pi / 2])
    ell = np.array([[0, 0], [0.08, 0], [0.08, 0.03], [0.03, 0.03], [0.03, 0.06], [0, 0.06]])
    assert turn_ambiguities(ell, 0.002) == ()


def test_an_outline_a_turn_cannot_show_is_at_goal_by_its_footprint():
    box = obj("box", _near_box(), [0.2, 0.2, 0.1], [0.5, 0.3, 0.4])
    ell = obj("ell", np.array([[0, 0], [0.08, 0], [0.08, 0.03], [0.03, 0.03], [0.03, 0.06], [0, 0.06]]),
              [0.2, 0.4, 0.0], [0.6, 0.1, 0.0])
    scene = make_scene(box, ell)
    state = scene.goal_state.copy()
    state[0] = _turned_about_centroid(box.polygon, box.goal, math.pi)
    state[1] = _turned_about_centroid(ell.polygon, ell.goal, math.pi)
    plain = goal_errors(scene, state)
    assert plain["box"].angle_rad > 3.0 and plain["ell"].angle_rad > 3.0
    errors, turned = goal_errors_up_to_turns(scene, state, 0.002)
    assert turned == ["box"]  # the box's footprint is at its goal; the L's turn shows
    assert errors["box"].within(0.005, math.radians(3)) and errors["ell"].angle_rad > 3.0


def test_the_loop_bench_judges_a_turn_by_the_position_tolerance():
    # r.4.3's o3: a near-rectangle whose half turn moves its outline by 3.0 mm (Hausdorff),
    # 1.5 mm on average, which perception cannot tell from its turned self
    from remp_robot.bench.loop import truth_errors
    from remp_robot.config import load_config

    poly = np.array([[0.0616, -0.0848], [0.0476, 0.0952], [-0.0644, 0.0832], [-0.0444, -0.0968]])
    o3 = obj("o3", poly, [0.2, 0.2, 0.0], [0.5, 0.3, 0.4], "push")
    scene = make_scene(o3)
    state = scene.goal_state.copy()
    state[0] = _turned_about_centroid(poly, o3.goal, math.pi)
    cfg = load_config()
    errors, turned = truth_errors(scene, state, cfg)  # the default: the position tolerance, 5 mm
    assert turned == ["o3"] and errors["o3"][1] < math.radians(3)
    errors, turned = truth_errors(scene, state, cfg, 0.002)  # one pixel: the turn shows
    assert turned == [] and errors["o3"][1] > 3.0
    printed = load_config(None, ["sim.appearance=printed"])  # a print tells the turn: judged by the angle
    assert truth_errors(scene, state, printed)[1] == []
