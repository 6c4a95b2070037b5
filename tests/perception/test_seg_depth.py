"""The depth segmenter: planar patches, print that does not split, colour at a thin rim."""
from __future__ import annotations

import numpy as np
import pytest

from remp_robot.config import PerceptionConfig
from remp_robot.perception.seg_depth import depth_labels, foreground, lab_image, table_colour

from tests.perception.synth import objects_of, place, printed_top, rect, view_of


def test_printed_top_stays_one_object():
    pose = [0.15, 0.10, 0.4]
    poly = place(rect(0.12, 0.08), pose)
    view = view_of([poly], poses=[pose], tops=[printed_top((200, 30, 40), seed=1)])
    seg = depth_labels(view, PerceptionConfig())
    assert seg.n == 1 and seg.info["colour_splits"] == 0
    (o,) = objects_of(view)
    assert o.area_m2 == pytest.approx(0.0096, rel=0.08)
    assert np.linalg.norm(o.pose[:2] - pose[:2]) < 0.0015


def test_touching_plain_objects_at_a_notch_split_by_colour():
    a = place(rect(0.06, 0.04), [0.10, 0.10, 0.0])
    b = place(rect(0.06, 0.04), [0.16, 0.115, 0.0])  # shares part of the edge x = 0.13: an L-like union
    objs = objects_of(view_of([a, b]))
    assert len(objs) == 2
    xs = sorted(o.pose[0] for o in objs)
    assert xs == pytest.approx([0.10, 0.16], abs=0.0015)
    assert all(o.area_m2 == pytest.approx(0.0024, rel=0.08) for o in objs)


def test_touching_printed_objects_are_not_cut_along_their_print():
    """Print on both tops: the colour edges are not object edges (the loop separates
    such touching look-alikes with their known outlines), so no extra fragments."""
    pa, pb = [0.10, 0.10, 0.0], [0.16, 0.115, 0.0]
    view = view_of([place(rect(0.06, 0.04), pa), place(rect(0.06, 0.04), pb)], poses=[pa, pb],
                   tops=[printed_top((200, 30, 40), 2), printed_top((40, 180, 60), 3)])
    assert len(objects_of(view)) <= 2


def test_same_colour_touching_objects_split_by_height():
    a = place(rect(0.06, 0.04), [0.10, 0.10, 0.0])
    b = place(rect(0.06, 0.04), [0.16, 0.10, 0.0])
    objs = objects_of(view_of([a, b], heights=[0.05, 0.03], colors=[(200, 30, 40)] * 2))
    assert sorted(round(o.height_m, 3) for o in objs) == [0.03, 0.05]


def test_thin_object_rim_comes_from_colour():
    """An 8 mm object whose outer 3 mm read only 3 mm high (mixed cells): the rim is kept
    where its colour is not the table's, and left out where it is table grey."""
    poly = place(rect(0.10, 0.06), [0.15, 0.10, 0.2])
    cfg = PerceptionConfig()
    coloured = objects_of(view_of([poly], heights=[0.008], colors=[(40, 60, 200)], bevel_m=0.003), cfg)
    grey = objects_of(view_of([poly], heights=[0.008], colors=[(140, 140, 140)], bevel_m=0.003), cfg)
    assert len(coloured) == 1 and len(grey) == 1
    assert coloured[0].area_m2 == pytest.approx(0.006, rel=0.06)
    assert grey[0].area_m2 < 0.9 * coloured[0].area_m2


def test_table_noise_is_not_an_object():
    view = view_of([place(rect(0.08, 0.05), [0.15, 0.10, 0.0])], heights=[0.008], noise_m=0.0008, seed=4)
    seg = depth_labels(view, PerceptionConfig())
    assert seg.n == 1


def test_table_colour_model():
    view = view_of([place(rect(0.08, 0.05), [0.15, 0.10, 0.0])])
    lab = lab_image(view.color)
    t = table_colour(view, lab)
    grey = lab_image(np.full((1, 1, 3), 140, np.uint8))[0, 0]
    assert np.allclose(t.lab, grey, atol=0.5) and t.spread < 1.0
    fg = foreground(view, PerceptionConfig())
    assert abs(int(fg.sum()) - 1000) < 80  # 0.004 m2 of 2 mm cells
