"""Match the objects of a start view to those of a goal view.

Pair cost: the weighted sum (:data:`TERM_WEIGHTS`) of four normalised terms, each 1.0 at its tolerance --
colour (CIE Lab distance / ``COLOR_TOL``), outline area (relative difference / ``AREA_TOL``),
height (difference / ``HEIGHT_TOL_M``) and shape (mean outline distance after registering
the start object's polygon onto the goal mask / ``SHAPE_TOL_M``).  A pair with any term
above ``match_max_cost`` cannot match.  The one-to-one assignment of least total cost
(``scipy.optimize.linear_sum_assignment``) is then checked: a start object left without a goal raises
:class:`MissingObjectError`, a goal object left over :class:`ExtraObjectError`, and two
pairs whose swapped pairing costs less than ``match_ambiguity_margin`` more are either
look-alikes (:func:`lookalike`: the same kind of object; the cheaper pairing is kept and
the pair reported) or an
:class:`AmbiguousMatchError`.
Ids and order play no part, so shuffled ids and rotated objects are matched the same.

Colour is compared with lightness at half weight (a change of light moves L most).  The
registration that gives the shape term also gives the goal pose, and there the start
object's top (its print) settles the turns a nearly symmetric outline cannot
(:mod:`~remp_robot.perception.appearance`).  Views are assumed to share one resolution.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from remp_robot.config import PerceptionConfig
from remp_robot.perception.appearance import TopAppearance, appearance_of
from remp_robot.perception.errors import AmbiguousMatchError, ExtraObjectError, MissingObjectError
from remp_robot.perception.ortho import OrthoGrid
from remp_robot.perception.polygons import PerceivedObject, signed_area
from remp_robot.perception.registration import APPEARANCE_MIN_CONTRAST, Registration, register_object

log = logging.getLogger(__name__)

COLOR_TOL = 15.0
AREA_TOL = 0.15
HEIGHT_TOL_M = 0.01
SHAPE_TOL_M = 0.003
_INF = 1e9
# a pair's cost: the terms weighted by how well they tell objects apart -- the outline
# most (its noise is a fraction of its tolerance), the perceived area least (the visible
# side walls of a tilted view move it by several per cent)
TERM_WEIGHTS = np.array([1.0, 0.5, 1.0, 2.0])


@dataclass(frozen=True)
class Match:
    """``start`` and ``goal`` index their lists; ``registration.pose`` places the start
    object's ``polygon_local`` in the goal view (its goal pose in the start object's frame)."""

    start: int
    goal: int
    cost: float
    terms: tuple[float, float, float, float]
    registration: Registration


@dataclass(frozen=True)
class Association:
    """matches: one per start object.  lookalikes: pairs of start indices that are the
    same kind of object (same outline, height, colour and print within the tolerances),
    whose two pairings cost about the same; the cheaper one was kept."""

    matches: tuple[Match, ...]
    lookalikes: tuple[tuple[int, int], ...] = ()

    def goal_of(self, start: int) -> Match:
        for m in self.matches:
            if m.start == start:
                return m
        raise KeyError(start)


def describe(o: PerceivedObject, view: str, i: int) -> str:
    return (f"{view} object {i} ({o.color}, {o.area_m2 * 1e4:.0f} cm2, {o.height_m * 1000:.0f} mm tall, "
            f"at x={o.pose[0]:.3f} y={o.pose[1]:.3f})")


def colour_distance(a: np.ndarray, b: np.ndarray) -> float:
    """CIE Lab distance with lightness at half weight."""
    d = np.asarray(a, float) - np.asarray(b, float)
    return float(np.sqrt((0.5 * d[0]) ** 2 + d[1] ** 2 + d[2] ** 2))


def pair_terms(a: PerceivedObject, b: PerceivedObject, goal_grid: OrthoGrid, cfg: PerceptionConfig,
               register: bool, appearance: TopAppearance | None = None
               ) -> tuple[tuple[float, float, float, float], Registration | None]:
    """The four cost terms of matching ``a`` (start, its top ``appearance``) with ``b`` (goal)."""
    t_col = colour_distance(a.lab, b.lab) / COLOR_TOL
    aa, ab = signed_area(a.polygon), signed_area(b.polygon)  # less orientation-dependent than mask areas
    t_area = abs(aa - ab) / max(aa, ab) / AREA_TOL
    t_h = abs(a.height_m - b.height_m) / HEIGHT_TOL_M
    if not register:
        return (t_col, t_area, t_h, np.inf), None
    # the start's own pose as the prior: a goal the outline cannot tell from its turn (and
    # no print settles, and the turn hardly moves the footprint) is read at the smallest
    # turn from where the object stands
    reg = register_object(a.outline_local, b, goal_grid, prior=np.asarray(a.pose, float),
                          step_rad=cfg.registration_step_rad, appearance=appearance, flip_tie_px=cfg.flip_tie_px,
                          flips_to_prior=True, flip_footprint_m=cfg.flip_footprint_m)
    return (t_col, t_area, t_h, reg.error_m / SHAPE_TOL_M), reg


def associate(start: Sequence[PerceivedObject], goal: Sequence[PerceivedObject], goal_grid: OrthoGrid,
              cfg: PerceptionConfig) -> Association:
    """Match every start object to one goal object (see the module docstring)."""
    n, m = len(start), len(goal)
    cost = np.full((n, m), _INF)
    terms: dict[tuple[int, int], tuple] = {}
    regs: dict[tuple[int, int], Registration] = {}
    for i, a in enumerate(start):
        app = appearance_of(a, goal_grid)
        for j, b in enumerate(goal):
            t, _ = pair_terms(a, b, goal_grid, cfg, register=False)
            if max(t[:3]) > cfg.match_max_cost:
                continue  # cheap gates first: registration only for plausible pairs
            t, reg = pair_terms(a, b, goal_grid, cfg, register=True, appearance=app)
            if max(t) > cfg.match_max_cost:
                continue
            cost[i, j] = float(np.dot(TERM_WEIGHTS, t))
            terms[i, j], regs[i, j] = t, reg
    rows, cols = linear_sum_assignment(cost)
    pairs = [(int(i), int(j)) for i, j in zip(rows, cols) if cost[i, j] < _INF]
    got_s = {i for i, _ in pairs}
    got_g = {j for _, j in pairs}
    missing = [i for i in range(n) if i not in got_s]
    extra = [j for j in range(m) if j not in got_g]
    counts = f"the start view shows {n} objects, the goal view {m}"
    if missing:
        raise MissingObjectError(f"{counts}; not in the goal view: "
                                 + "; ".join(describe(start[i], "start", i) for i in missing)
                                 + ("; goal objects left over: " + "; ".join(describe(goal[j], "goal", j) for j in extra)
                                    if extra else ""))
    if extra:
        raise ExtraObjectError(f"{counts}; not in the start view: "
                               + "; ".join(describe(goal[j], "goal", j) for j in extra))
    goal_of = dict(pairs)
    lookalikes: list[tuple[int, int]] = []
    for i, k in ((i, k) for i in range(n) for k in range(i + 1, n)):
        j, l = goal_of[i], goal_of[k]
        swapped = cost[i, l] + cost[k, j]
        if swapped >= _INF or swapped - cost[i, j] - cost[k, l] >= cfg.match_ambiguity_margin:
            continue
        if not lookalike(start[i], start[k], goal_grid, cfg):
            raise AmbiguousMatchError(
                f"{describe(start[i], 'start', i)} and {describe(start[k], 'start', k)} fit {describe(goal[j], 'goal', j)} "
                f"and {describe(goal[l], 'goal', l)} about as well either way round (costs {cost[i, j] + cost[k, l]:.2f} "
                f"and {swapped:.2f}) but are not alike")
        # the same kind of object: the cheaper pairing stands.  Two boxes a millimetre or two
        # apart in size cost about as much apart as two identical boxes seen at different
        # turns (rasterisation), so no margin tells them apart; the cheaper pairing is the
        # likelier one for the first and harmless for the second
        lookalikes.append((i, k))
        log.info("start objects %d and %d are look-alikes: kept the cheaper pairing (%.2f against %.2f)",
                 i, k, cost[i, j] + cost[k, l], swapped)
    pairs = sorted(goal_of.items())
    out = tuple(Match(i, j, float(cost[i, j]), tuple(float(x) for x in terms[i, j]), regs[i, j]) for i, j in pairs)
    log.debug("associated %d objects, worst cost %.3f", len(out), max((x.cost for x in out), default=0.0))
    return Association(out, tuple(lookalikes))


def lookalike(a: PerceivedObject, b: PerceivedObject, grid: OrthoGrid, cfg: PerceptionConfig) -> bool:
    """Whether two objects of one view are the same kind: every cost term of pairing them
    (colour, area, height, outline) at most half its tolerance, and their tops alike."""
    t, _ = pair_terms(a, b, grid, cfg, register=False)
    if max(t[:3]) > 0.5:
        return False
    app = appearance_of(a, grid)
    t, reg = pair_terms(a, b, grid, cfg, register=True, appearance=app)
    if max(t) > 0.5:
        return False
    if app is None or b.top_lab is None or app.contrast < APPEARANCE_MIN_CONTRAST:
        return True  # plain tops: nothing more to compare
    cost = float(app.costs(reg.pose[None], b.top_lab, grid, (b.bbox_px[0], b.bbox_px[1]))[0])
    return cost < 0.5 * app.contrast
