"""Registration of a known footprint: pose, symmetry, and near-ties settled by prior or print."""
from __future__ import annotations

import numpy as np
import pytest

from remp_robot.geometry.footprint import turn_displacement_m
from remp_robot.model.pose import wrap_angle as wrap
from remp_robot.perception import register_mask, rotational_symmetry
from remp_robot.perception.appearance import appearance_of
from remp_robot.perception.registration import register_object

from tests.perception.synth import GRID, L_SHAPE, objects_of, place, printed_top, rect, view_of


def test_rotational_symmetry_orders():
    assert rotational_symmetry(rect(0.1, 0.1)) == 4
    assert rotational_symmetry(rect(0.1, 0.05)) == 2
    assert rotational_symmetry(L_SHAPE) == 1
    tri = np.array([[np.cos(a), np.sin(a)] for a in np.arange(3) * 2 * np.pi / 3]) * 0.05 + [0.02, 0.01]
    assert rotational_symmetry(tri) == 3
    near = rect(0.1, 0.05).copy()
    near[0] += [0.0003, 0.0]  # 0.3 % of the area off: symmetric loosely, not strictly
    assert rotational_symmetry(near) == 2 and rotational_symmetry(near, tol=0.002) == 1


@pytest.mark.parametrize("theta", [0.3, -2.5, 3.0])
def test_registration_of_asymmetric_shape(theta):
    pose = np.array([0.14, 0.09, theta])
    (o,) = objects_of(view_of([place(L_SHAPE, pose)]))
    r = register_mask(L_SHAPE, o.mask, GRID, (o.bbox_px[0], o.bbox_px[1]))
    assert r.symmetry == 1
    assert np.linalg.norm(r.pose[:2] - pose[:2]) < 0.001
    assert abs(wrap(r.pose[2] - theta)) < np.radians(1.0)
    assert r.iou > 0.9 and r.error_m < 0.001


def test_symmetric_shape_gets_stable_theta_near_prior():
    poly = rect(0.08, 0.04) + [0.01, 0.005]  # not centred on its own origin
    pose = np.array([0.15, 0.10, 0.2])
    (o,) = objects_of(view_of([place(poly, pose)]))
    off = (o.bbox_px[0], o.bbox_px[1])
    free = register_mask(poly, o.mask, GRID, off)
    assert free.symmetry == 2 and abs(free.pose[2] - 0.2) < np.radians(1.0)  # the equivalent nearest 0
    near = register_mask(poly, o.mask, GRID, off, prior=np.array([0, 0, 0.2 + np.pi - 0.1]))
    assert abs(wrap(near.pose[2] - (0.2 + np.pi))) < np.radians(1.0)
    # both place the same footprint
    assert np.allclose(place(poly, free.pose), place(poly, near.pose)[[2, 3, 0, 1]], atol=0.001)


def _printed_pair(turn: float):
    """A rectangle with a print, seen at pose A and (turned by ``turn``) at pose B."""
    pa, pb = np.array([0.10, 0.09, 0.3]), np.array([0.17, 0.11, 0.3 + turn])
    top = printed_top((200, 30, 40), seed=5)
    va = view_of([place(rect(0.10, 0.06), pa)], poses=[pa], tops=[top])
    vb = view_of([place(rect(0.10, 0.06), pb)], poses=[pb], tops=[top])
    (a,), (b,) = objects_of(va), objects_of(vb)
    return a, b


@pytest.mark.parametrize("turn", [0.0, np.pi])
def test_flip_of_a_symmetric_outline_is_settled_by_the_print(turn):
    """The outline fits both turns equally (searched as not symmetric); the print does not."""
    a, b = _printed_pair(turn)
    app = appearance_of(a, GRID)
    reg = register_object(a.outline_local, b, GRID, symmetry=1, appearance=app)
    assert reg.settled_by == "appearance"
    # the start object's frame, moved by the true motion
    want = wrap(a.pose[2] + turn)
    assert abs(wrap(reg.pose[2] - want)) < np.radians(1.5)
    # the print also wins over a prior that points at the other turn
    wrong = np.array([b.pose[0], b.pose[1], want + np.pi])
    reg2 = register_object(a.outline_local, b, GRID, prior=wrong, symmetry=1, appearance=app)
    assert reg2.settled_by == "appearance" and abs(wrap(reg2.pose[2] - want)) < np.radians(1.5)


def test_without_print_the_prior_settles_the_near_tie():
    a, b = _printed_pair(np.pi)
    for want in (a.pose[2] + np.pi, a.pose[2]):
        reg = register_object(a.outline_local, b, GRID, prior=np.array([0.0, 0.0, want]), symmetry=1)
        assert abs(wrap(reg.pose[2] - want)) < np.radians(1.5)


def test_truncated_scoring_and_extra_starts():
    """Part of the outline hidden by a touching neighbour of the same height and colour:
    with capped distances and the expected pose as a start the object is still placed."""
    pa, pb = np.array([0.10, 0.10, 0.0]), np.array([0.159, 0.10, 0.0])
    view = view_of([place(rect(0.06, 0.04), pa), place(rect(0.06, 0.04), pb)], colors=[(200, 30, 40)] * 2)
    (merged,) = objects_of(view)  # one patch: same height, one colour, convex union
    guess = pa + [0.004, -0.003, 0.03]
    reg = register_mask(rect(0.06, 0.04), merged.mask, GRID, (merged.bbox_px[0], merged.bbox_px[1]),
                        prior=guess, starts=(guess,), truncate_px=3.0)
    assert np.linalg.norm(reg.pose[:2] - pa[:2]) < 0.0015
    assert abs(wrap(reg.pose[2] - pa[2])) < np.radians(1.0)


def _near_symmetric_pair():
    """A box with one corner pulled out 1 mm: a half turn changes its outline by about a
    pixel, which the outline cannot settle; no print.  Seen at A, then turned by pi at B."""
    poly = rect(0.10, 0.06)
    poly[2] += [0.001, 0.001]
    pa, pb = np.array([0.10, 0.09, 0.3]), np.array([0.18, 0.11, 0.3 + np.pi + 0.05])
    (a,), (b,) = objects_of(view_of([place(poly, pa)])), objects_of(view_of([place(poly, pb)]))
    return a, b


def test_a_goal_the_outline_cannot_tell_from_its_turn_is_read_at_the_smallest_turn():
    a, b = _near_symmetric_pair()
    free = register_object(a.outline_local, b, GRID)  # no prior: the best score's reading
    assert free.turn_ambiguous and free.settled_by == "shape"
    for start_turn in (a.pose[2], a.pose[2] + np.pi):  # either reading of where it stands
        prior = np.array([a.pose[0], a.pose[1], start_turn])
        reg = register_object(a.outline_local, b, GRID, prior=prior, flips_to_prior=True)
        assert reg.turn_ambiguous
        # the goal reading nearest the prior: a turn of 0.05 rad, never of pi + 0.05
        assert abs(wrap(reg.pose[2] - start_turn)) < 0.05 + np.radians(2.0)
        assert reg.error_m == pytest.approx(free.error_m)  # the fit, whichever reading is kept


def test_a_turn_the_outline_shows_is_not_ambiguous():
    a, b = _printed_pair(0.7)
    reg = register_object(a.outline_local, b, GRID, prior=np.array([0, 0, a.pose[2] + np.pi]), flips_to_prior=True)
    assert not reg.turn_ambiguous  # a rectangle turned by 0.7 rad: the outline settles it


def test_a_near_tie_whose_turn_moves_the_footprint_is_read_by_the_outline():
    """A box with one corner pulled out 6 mm each way: its half turn fits the outline
    nearly as well (a mean over the outline) but moves the outline by 4.2 mm, more than
    ``flip_footprint_m``; the best fit is kept even with the start's prior at the other turn."""
    poly = rect(0.10, 0.06)
    poly[2] += [0.006, 0.006]
    assert 0.0040 < turn_displacement_m(poly, np.pi) < 0.0045
    pa, pb = np.array([0.10, 0.09, 0.3]), np.array([0.18, 0.11, 0.3 + np.pi + 0.05])
    (a,), (b,) = objects_of(view_of([place(poly, pa)])), objects_of(view_of([place(poly, pb)]))
    free = register_object(a.outline_local, b, GRID)
    assert free.rival_gap_px <= 0.6  # the outline's mean fit hardly tells the two turns
    assert abs(wrap(free.pose[2] - pb[2])) < np.radians(2.0)
    reg = register_object(a.outline_local, b, GRID, prior=np.asarray(a.pose, float), flips_to_prior=True)
    assert not reg.turn_ambiguous and reg.settled_by == "shape"
    assert abs(wrap(reg.pose[2] - pb[2])) < np.radians(2.0)
    # with a looser footprint bound the same near tie is read at the smallest turn
    loose = register_object(a.outline_local, b, GRID, prior=np.asarray(a.pose, float), flips_to_prior=True,
                            flip_footprint_m=0.01)
    assert loose.turn_ambiguous and abs(wrap(loose.pose[2] - pa[2])) < 0.05 + np.radians(2.0)
