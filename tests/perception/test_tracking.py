"""Later looks: known outlines searched for near where they are expected."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from remp_robot.config import PerceptionConfig
from remp_robot.model.pose import wrap_angle as wrap
from remp_robot.perception import MissingObjectError
from remp_robot.perception.tracking import footprint_cells, observe_known, track

from tests.perception.synth import GRID, L_SHAPE, objects_of, place, printed_top, rect, view_of

SHAPES = [rect(0.06, 0.04), L_SHAPE, rect(0.05, 0.05)]
FIRST = [np.array([0.07, 0.06, 0.1]), np.array([0.20, 0.06, 0.5]), np.array([0.15, 0.15, 0.0])]
CFG = PerceptionConfig()


def _frame(poses, shapes=SHAPES, colors=None, **kw):
    return view_of([place(s, p) for s, p in zip(shapes, poses)], colors=colors, **kw)


def _known(colors=None):
    view = _frame(FIRST, colors=colors)
    objs = objects_of(view)
    # order the known objects like SHAPES (by nearest first pose)
    order = [int(np.argmin([np.linalg.norm(o.pose[:2] - p[:2]) for o in objs])) for p in FIRST]
    return [objs[k] for k in order]


def _moved(known, moves):
    """Expected poses of the known frames after rigid moves ``(dx, dy, dtheta)`` about each first pose."""
    out = []
    for o, p, mv in zip(known, FIRST, moves):
        c, s = np.cos(mv[2]), np.sin(mv[2])
        d = o.pose[:2] - p[:2]
        out.append(np.array([p[0] + mv[0] + c * d[0] - s * d[1], p[1] + mv[1] + s * d[0] + c * d[1], o.pose[2] + mv[2]]))
    return np.array(out)


def test_known_objects_found_near_where_expected():
    known = _known()
    moves = [(0.004, -0.003, 0.02), (-0.002, 0.005, -0.03), (0.0, 0.0, 0.0)]
    truth = _moved(known, moves)
    view = _frame([p + np.array(m) for p, m in zip(FIRST, moves)])
    tr = track(known, view, _moved(known, [(0, 0, 0)] * 3), CFG)  # expected: where they were
    assert tr.missing == () and tr.extras == ()
    for f, t in zip(tr.found, truth):
        assert f.how == "tracked" and f.cover > 0.9
        assert np.linalg.norm(f.registration.pose[:2] - t[:2]) < 0.0015
        assert abs(wrap(f.registration.pose[2] - t[2])) < np.radians(1.0)


def test_touching_lookalikes_are_told_apart_by_their_outlines():
    """Two same-colour boxes of one height placed touching: one segment, two objects."""
    shapes = [rect(0.06, 0.04), rect(0.06, 0.04)]
    first = [np.array([0.08, 0.10, 0.0]), np.array([0.20, 0.10, 0.0])]
    v0 = view_of([place(s, p) for s, p in zip(shapes, first)], colors=[(200, 30, 40)] * 2)
    known = sorted(objects_of(v0), key=lambda o: o.pose[0])
    after = [first[0], np.array([0.1405, 0.10, 0.0])]  # the second pushed against the first
    v1 = view_of([place(s, p) for s, p in zip(shapes, after)], colors=[(200, 30, 40)] * 2)
    assert len(objects_of(v1)) == 1  # segmenting from nothing sees one object
    expected = np.array([known[0].pose, [0.1405 + known[1].pose[0] - 0.20, known[1].pose[1], known[1].pose[2]]])
    expected[1, :2] += [0.003, 0.002]
    tr = track(known, v1, expected, CFG)
    assert tr.missing == ()
    assert tr.found[1].registration.pose[0] == pytest.approx(0.1405 + known[1].pose[0] - 0.20, abs=0.0015)
    assert tr.found[0].registration.pose[0] == pytest.approx(known[0].pose[0], abs=0.0015)


def test_missing_object_is_named(caplog):
    known = _known()
    view = _frame(FIRST[:2], shapes=SHAPES[:2])
    with pytest.raises(MissingObjectError, match=r"1 of the 3 known objects not seen: o2 \(.* expected at x=0.150"):
        observe_known(known, view, _moved(known, [(0, 0, 0)] * 3), CFG, names=["o0", "o1", "o2"])


def test_extra_object_is_a_warning_with_its_place(caplog):
    known = _known()
    view = _frame(FIRST + [np.array([0.25, 0.16, 0.0])], shapes=SHAPES + [rect(0.04, 0.03)],
                  colors=[(200, 30, 40), (40, 180, 60), (50, 80, 220), (240, 220, 30)])
    with caplog.at_level(logging.WARNING):
        tr = observe_known(known, view, _moved(known, [(0, 0, 0)] * 3), CFG)
    assert len(tr.extras) == 1
    assert tr.extras[0].xy == pytest.approx((0.25, 0.16), abs=0.003)
    assert tr.extras[0].area_m2 == pytest.approx(0.0012, rel=0.25)
    assert "the goal does not have" in caplog.text and "x=0.250" in caplog.text


def test_object_moved_far_is_searched_for():
    known = _known()
    moved = [FIRST[0], FIRST[1], np.array([0.26, 0.16, 0.8])]  # the square slid 11 cm
    tr = track(known, _frame(moved), _moved(known, [(0, 0, 0)] * 3), CFG)
    assert tr.missing == ()
    assert tr.found[2].how == "searched"
    assert np.linalg.norm(tr.found[2].registration.pose[:2] - _moved(known, [(0, 0, 0), (0, 0, 0), (0.11, 0.01, 0.8)])[2][:2]) < 0.002


def test_object_pushed_far_against_a_found_one_is_searched_for():
    """r.5.2 in the closed loop: a push dragged a known object 13 cm away until it lay
    against a found one of the same height; the whole view's segments had the two as one
    (and as most of it explained), so the search never tried it.  The part of that
    segment that no found footprint explains is the missing object."""
    known = _known()
    c, s = np.cos(0.1), np.sin(0.1)
    beside = FIRST[0][:2] + np.array([-s, c]) * (0.02 + 0.025 + 0.0005)  # along the box's side, 0.5 mm off
    moved = [FIRST[0], FIRST[1], np.array([beside[0], beside[1], 0.1])]
    view = _frame(moved)
    assert len(objects_of(view)) == 2  # from nothing: the square and the box are one segment
    tr = track(known, view, _moved(known, [(0, 0, 0)] * 3), CFG)
    assert tr.missing == () and tr.extras == ()
    assert [f.how for f in tr.found] == ["tracked", "tracked", "searched"]
    truth = _moved(known, [(0, 0, 0), (0, 0, 0), (beside[0] - FIRST[2][0], beside[1] - FIRST[2][1], 0.1)])
    assert np.linalg.norm(tr.found[2].registration.pose[:2] - truth[2][:2]) < 0.002
    assert np.linalg.norm(tr.found[0].registration.pose[:2] - known[0].pose[:2]) < 0.0015


def test_near_symmetric_turn_settled_by_print_between_looks():
    """A printed box turned by pi since the last look: the print says so even though
    the prior (where it was expected) says otherwise."""
    p0 = np.array([0.15, 0.10, 0.2])
    top = printed_top((40, 180, 60), seed=7)
    (k,) = objects_of(view_of([place(rect(0.10, 0.06), p0)], poses=[p0], tops=[top]))
    p1 = p0 + [0.0, 0.0, np.pi]
    v1 = view_of([place(rect(0.10, 0.06), p1)], poses=[p1], tops=[top])
    tr = track([k], v1, np.array([k.pose]), CFG)
    reg = tr.found[0].registration
    assert reg.settled_by == "appearance"
    assert abs(wrap(reg.pose[2] - (k.pose[2] + np.pi))) < np.radians(1.5)


def test_footprint_cells_area():
    cells = footprint_cells(view_of([]), rect(0.06, 0.04), np.array([0.1, 0.1, 0.3]))
    assert cells.sum() * GRID.resolution_m**2 == pytest.approx(0.0024, rel=0.05)
