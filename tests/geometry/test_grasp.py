"""Where the cups go: every grasp that fits, the best first, and distinct alternatives."""
from __future__ import annotations

import math

import numpy as np

from tests.conftest import rect
from remp_robot.geometry.grasp import choose_grasps, grasp_candidates

SPACING, RADIUS = 0.04, 0.01


def _decagon(r: float) -> np.ndarray:
    t = np.radians(np.arange(0, 360, 36))
    return np.column_stack([r * np.cos(t), r * np.sin(t)])


def test_the_best_grasp_is_at_the_centroid_along_the_long_side():
    g = grasp_candidates(rect(0.12, 0.08), SPACING, RADIUS)[0]
    assert abs(g.x) < 1e-9 and abs(g.y) < 1e-9 and abs(math.remainder(g.phi, math.pi)) < 1e-9
    assert math.isclose(g.clearance_m, 0.04 - RADIUS, abs_tol=1e-9)  # the sides 40 mm from each cup centre


def test_every_candidate_fits_with_its_clearance_and_they_come_best_first():
    cands = grasp_candidates(rect(0.10, 0.07), SPACING, RADIUS)
    assert len(cands) > 10
    assert all(c.clearance_m >= 0.002 for c in cands)
    off = [math.hypot(c.x, c.y) for c in cands]
    assert off[0] == 0.0 and all(b >= a - 1e-4 for a, b in zip(off, off[1:]))  # nearest the centroid first
    assert cands[0].clearance_m == max(c.clearance_m for c in cands if math.hypot(c.x, c.y) == 0.0)


def test_alternatives_put_a_cup_at_least_the_separation_elsewhere():
    gs = choose_grasps(rect(0.10, 0.07), SPACING, RADIUS, n=4)
    assert len(gs) == 4 and gs[0] == grasp_candidates(rect(0.10, 0.07), SPACING, RADIUS)[0]
    for i, a in enumerate(gs):
        for b in gs[:i]:
            assert a.cup_shift(b, SPACING) >= 0.003
    # the cups are interchangeable: a half turn of the cup axis puts them on the same spots
    g = gs[0]
    assert g.cup_shift(type(g)(g.x, g.y, g.phi + math.pi, g.clearance_m), SPACING) < 1e-12


def test_a_face_that_barely_takes_the_cups_has_one_grasp_and_a_smaller_one_none():
    # 8.1's o2: a decagon whose top takes the 60 mm cup span with about 2 mm to spare
    tight = _decagon(0.0335)
    assert len(choose_grasps(tight, SPACING, RADIUS)) >= 1
    assert grasp_candidates(_decagon(0.032), SPACING, RADIUS) == []
    assert choose_grasps(_decagon(0.032), SPACING, RADIUS) == []
