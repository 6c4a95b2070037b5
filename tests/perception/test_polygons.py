"""Masks to objects: outline, pose, height, colour, white balance on the table."""
from __future__ import annotations

import numpy as np
import pytest

from remp_robot.perception.polygons import make_object, signed_area, table_gain

from tests.perception.synth import L_SHAPE, objects_of, place, rect, view_of


def test_object_outline_pose_height_colour():
    poly = place(L_SHAPE, [0.15, 0.10, 0.6])
    (o,) = objects_of(view_of([poly], colors=[(10, 200, 250)]))
    assert signed_area(o.polygon) > 0
    assert o.height_m == pytest.approx(0.05, abs=1e-6)
    assert o.color == "#0ac8fa"
    assert o.bbox_px[2] > o.bbox_px[0] and o.mask.shape == (o.bbox_px[3] - o.bbox_px[1], o.bbox_px[2] - o.bbox_px[0])
    assert -np.pi / 2 <= o.pose[2] < np.pi / 2
    assert abs(signed_area(o.polygon) - signed_area(poly)) < 0.06 * signed_area(poly)
    # the dense contour: many more points than the simplified outline, the same shape
    assert len(o.contour_local) > 5 * len(o.polygon_local)
    assert abs(signed_area(o.contour_local) - signed_area(poly)) < 0.03 * signed_area(poly)  # closer than the simplified one
    assert o.top_lab.shape == o.mask.shape + (3,)


def test_colour_is_white_balanced_on_the_table():
    poly = place(rect(0.08, 0.05), [0.15, 0.10, 0.3])
    (bright,) = objects_of(view_of([poly], colors=[(200, 120, 40)]))
    (dim,) = objects_of(view_of([poly], colors=[(200, 120, 40)], gain=0.6))
    assert bright.color != dim.color  # what the camera saw differs ...
    assert np.linalg.norm(bright.lab - dim.lab) < 3.0  # ... the colour relative to the table does not
    assert np.allclose(table_gain(view_of([], gain=0.6)), 150 / 84, rtol=0.02)


def test_make_object_of_empty_mask_is_none():
    v = view_of([])
    assert make_object(v, np.zeros(v.grid.shape, bool), 1, 0.002) is None
