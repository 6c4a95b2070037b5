"""Start view to goal view: one-to-one by colour, area, height and outline (scipy's
assignment), missing and extra objects named, look-alikes reported and paired the cheaper way."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from remp_robot.config import PerceptionConfig
from remp_robot.perception import AmbiguousMatchError, ExtraObjectError, MissingObjectError, associate
from remp_robot.perception import association as assoc_mod

from tests.perception.synth import L_SHAPE, objects_of, place, rect, view_of

SHAPES = [L_SHAPE, rect(0.05, 0.03), rect(0.04, 0.04)]
START = [[0.06, 0.05, 0.0], [0.20, 0.05, 0.3], [0.22, 0.15, 0.0]]
GOAL = [[0.20, 0.06, 2.0], [0.07, 0.15, -1.0], [0.08, 0.06, 0.7]]


def _views():
    s = view_of([place(p, q) for p, q in zip(SHAPES, START)])
    g = view_of([place(p, q) for p, q in zip(SHAPES, GOAL)])
    return s, objects_of(s), g, objects_of(g)


def test_association_by_shape_and_colour_survives_shuffle_and_rotation():
    _, s_objs, g_view, g_objs = _views()
    perm = np.random.default_rng(1).permutation(len(g_objs))
    goal = [g_objs[k] for k in perm]
    assoc = associate(s_objs, goal, g_view.grid, PerceptionConfig())
    assert len(assoc.matches) == 3 and not assoc.lookalikes
    for m in assoc.matches:
        a, b = s_objs[m.start], goal[m.goal]
        assert a.color == b.color
        assert m.registration.iou > 0.85


def test_assignment_has_the_least_total_cost():
    """Same-colour objects of three sizes: the assignment is the cheapest of all
    permutations of the pair costs (as scipy's linear_sum_assignment guarantees)."""
    shapes = [rect(0.05, 0.03), rect(0.055, 0.033), rect(0.06, 0.036)]
    s = view_of([place(p, q) for p, q in zip(shapes, START)], colors=[(200, 30, 40)] * 3)
    g = view_of([place(p, q) for p, q in zip(shapes, GOAL)], colors=[(200, 30, 40)] * 3)
    so, go = objects_of(s), objects_of(g)
    cfg = PerceptionConfig(match_ambiguity_margin=0.0)
    assoc = associate(so, go, g.grid, cfg)
    cost = {}
    for i, a in enumerate(so):
        for j, b in enumerate(go):
            t, _ = assoc_mod.pair_terms(a, b, g.grid, cfg, register=True)
            cost[i, j] = float(np.dot(assoc_mod.TERM_WEIGHTS, t)) if max(t) <= cfg.match_max_cost else 1e9
    best = min(sum(cost[i, p[i]] for i in range(3)) for p in itertools.permutations(range(3)))
    assert sum(m.cost for m in assoc.matches) == pytest.approx(best, rel=1e-6)
    assert all(so[m.start].area_m2 == pytest.approx(go[m.goal].area_m2, rel=0.1) for m in assoc.matches)


def test_missing_and_extra_are_named_with_the_counts():
    _, s_objs, g_view, g_objs = _views()
    cfg = PerceptionConfig()
    with pytest.raises(MissingObjectError, match=r"start view shows 3 objects, the goal view 2; not in the goal view: "
                                                 r"start object \d \(#"):
        associate(s_objs, g_objs[:2], g_view.grid, cfg)
    with pytest.raises(ExtraObjectError, match=r"shows 2 objects, the goal view 3; not in the start view: goal object"):
        associate(s_objs[:2], g_objs, g_view.grid, cfg)


def _twins():
    a = view_of([place(rect(0.05, 0.03), [0.07, 0.06, 0]), place(rect(0.05, 0.03), [0.2, 0.12, 1.0])],
                colors=[(200, 30, 40)] * 2)
    b = view_of([place(rect(0.05, 0.03), [0.09, 0.07, 0.5]), place(rect(0.05, 0.03), [0.22, 0.12, 0])],
                colors=[(200, 30, 40)] * 2)
    return objects_of(a), objects_of(b), b.grid


def test_lookalikes_are_reported_and_paired_the_cheaper_way():
    s, g, grid = _twins()
    cfg = PerceptionConfig()
    assoc = associate(s, g, grid, cfg)
    assert assoc.lookalikes == ((0, 1),)
    kept = sum(m.cost for m in assoc.matches)
    swapped = sum(pair_terms_cost(s[m.start], g[1 - m.goal], grid, cfg) for m in assoc.matches)
    assert kept <= swapped < kept + cfg.match_ambiguity_margin


def pair_terms_cost(a, b, grid, cfg) -> float:
    t, _ = assoc_mod.pair_terms(a, b, grid, cfg, register=True)
    return float(np.dot(assoc_mod.TERM_WEIGHTS, t))


def test_near_tie_between_objects_that_are_not_alike_is_refused(monkeypatch):
    s, g, grid = _twins()
    monkeypatch.setattr(assoc_mod, "lookalike", lambda *a, **k: False)
    with pytest.raises(AmbiguousMatchError, match="about as well either way round"):
        associate(s, g, grid, PerceptionConfig())


def test_lookalike_needs_the_same_outline_and_colour():
    s, _, grid = _twins()
    cfg = PerceptionConfig()
    assert assoc_mod.lookalike(s[0], s[1], grid, cfg)
    other = objects_of(view_of([place(rect(0.05, 0.03), [0.07, 0.06, 0]), place(L_SHAPE, [0.2, 0.12, 1.0])],
                               colors=[(200, 30, 40)] * 2))
    assert not assoc_mod.lookalike(other[0], other[1], grid, cfg)
    blue = objects_of(view_of([place(rect(0.05, 0.03), [0.07, 0.06, 0]), place(rect(0.05, 0.03), [0.2, 0.12, 1.0])],
                              colors=[(200, 30, 40), (40, 60, 220)]))
    assert not assoc_mod.lookalike(blue[0], blue[1], grid, cfg)
