"""Top appearance: samples in the object frame, mean-free costs, contrast."""
from __future__ import annotations

import numpy as np

from remp_robot.perception.appearance import appearance_of, inner_points
from remp_robot.perception.polygons import balanced_lab, table_gain

from tests.perception.synth import GRID, objects_of, place, printed_top, rect, view_of


def _seen(pose, gain=1.0, top=None):
    view = view_of([place(rect(0.10, 0.06), pose)], poses=[pose], tops=[top], gain=gain)
    (o,) = objects_of(view)
    return view, o


def test_inner_points_stay_inside_the_inset_outline():
    pts = inner_points(rect(0.10, 0.06), 0.002, 0.004)
    assert len(pts) > 100
    assert np.abs(pts[:, 0]).max() <= 0.046 and np.abs(pts[:, 1]).max() <= 0.026


def test_cost_is_low_at_the_true_pose_and_high_turned():
    top = printed_top((40, 180, 60), seed=2)
    _, a = _seen(np.array([0.10, 0.09, 0.2]), top=top)
    pb = np.array([0.18, 0.11, -0.5])
    vb, b = _seen(pb, gain=0.7, top=top)  # another place, another light
    app = appearance_of(a, GRID)
    assert app.contrast > 5.0
    lab = balanced_lab(vb.color, table_gain(vb))
    # the start object's frame at its true pose in view B: its canonical pose moved rigidly
    move = pb[2] - 0.2
    c, s = np.cos(move), np.sin(move)
    p_a = a.pose.copy()
    d = p_a[:2] - [0.10, 0.09]
    true = np.array([*(pb[:2] + [c * d[0] - s * d[1], s * d[0] + c * d[1]]), p_a[2] + move])
    turned = true + [0.0, 0.0, np.pi]
    right, wrong = app.costs(np.stack([true, turned]), lab, GRID)
    assert right < 4.0 and wrong > right + 5.0


def test_plain_top_has_no_contrast():
    _, a = _seen(np.array([0.12, 0.10, 0.1]))
    assert appearance_of(a, GRID).contrast < 1.0
