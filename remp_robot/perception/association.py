"""Match the objects of a start view to those of a goal view.

Pair cost: the mean of four normalised terms, each 1.0 at its tolerance --
colour (CIE Lab distance / ``COLOR_TOL``), outline area (relative difference / ``AREA_TOL``),
height (difference / ``HEIGHT_TOL_M``) and shape (mean outline distance after registering
the start object's polygon onto the goal mask / ``SHAPE_TOL_M``).  A pair with any term
above ``match_max_cost`` cannot match.  The one-to-one assignment of least total cost
(Hungarian method) is then checked: a start object left without a goal raises
:class:`MissingObjectError`, a goal object left over :class:`ExtraObjectError`, and a
pair for which another pairing (of either object) costs less than
``match_ambiguity_margin`` more raises :class:`AmbiguousMatchError` (identical objects).
Ids and order play no part, so shuffled ids and rotated objects are matched the same.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from remp_robot.config import PerceptionConfig
from remp_robot.perception.errors import AmbiguousMatchError, ExtraObjectError, MissingObjectError
from remp_robot.perception.ortho import OrthoGrid
from remp_robot.perception.polygons import PerceivedObject, signed_area
from remp_robot.perception.registration import Registration, register_object

log = logging.getLogger(__name__)

COLOR_TOL = 15.0
AREA_TOL = 0.15
HEIGHT_TOL_M = 0.01
SHAPE_TOL_M = 0.003
_INF = 1e9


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
    matches: tuple[Match, ...]

    def goal_of(self, start: int) -> Match:
        for m in self.matches:
            if m.start == start:
                return m
        raise KeyError(start)


def hungarian(cost: np.ndarray) -> np.ndarray:
    """Minimum-cost assignment of a ``(n, m)`` matrix with ``n <= m``: ``(n,)`` column
    per row (O(n^2 m), shortest augmenting paths with potentials)."""
    n, m = cost.shape
    if n > m:
        raise ValueError("hungarian needs rows <= columns")
    u, v = np.zeros(n + 1), np.zeros(m + 1)
    p = np.zeros(m + 1, dtype=int)
    way = np.zeros(m + 1, dtype=int)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(m + 1, np.inf)
        used = np.zeros(m + 1, dtype=bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            cur = cost[i0 - 1] - u[i0] - v[1:]
            free = ~used[1:]
            upd = free & (cur < minv[1:])
            minv[1:][upd] = cur[upd]
            way[1:][upd] = j0
            cand = np.where(free, minv[1:], np.inf)
            j1 = int(np.argmin(cand)) + 1
            delta = cand[j1 - 1]
            u[p[used]] += delta
            v[used] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
    out = np.full(n, -1)
    for j in range(1, m + 1):
        if p[j]:
            out[p[j] - 1] = j - 1
    return out


def describe(o: PerceivedObject, view: str, i: int) -> str:
    return (f"{view} object {i} ({o.color}, {o.area_m2 * 1e4:.0f} cm2, {o.height_m * 1000:.0f} mm tall, "
            f"at x={o.pose[0]:.3f} y={o.pose[1]:.3f})")


def pair_terms(a: PerceivedObject, b: PerceivedObject, goal_grid: OrthoGrid, cfg: PerceptionConfig,
               register: bool) -> tuple[tuple[float, float, float, float], Registration | None]:
    """The four cost terms of matching ``a`` (start) with ``b`` (goal)."""
    t_col = float(np.linalg.norm(a.lab - b.lab)) / COLOR_TOL
    aa, ab = signed_area(a.polygon), signed_area(b.polygon)  # less orientation-dependent than mask areas
    t_area = abs(aa - ab) / max(aa, ab) / AREA_TOL
    t_h = abs(a.height_m - b.height_m) / HEIGHT_TOL_M
    if not register:
        return (t_col, t_area, t_h, np.inf), None
    reg = register_object(a.polygon_local, b, goal_grid, step_rad=cfg.registration_step_rad)
    return (t_col, t_area, t_h, reg.error_m / SHAPE_TOL_M), reg


def associate(start: Sequence[PerceivedObject], goal: Sequence[PerceivedObject], goal_grid: OrthoGrid,
              cfg: PerceptionConfig) -> Association:
    """Match every start object to one goal object (see the module docstring)."""
    n, m = len(start), len(goal)
    cost = np.full((n, m), _INF)
    terms: dict[tuple[int, int], tuple] = {}
    regs: dict[tuple[int, int], Registration] = {}
    for i, a in enumerate(start):
        for j, b in enumerate(goal):
            t, _ = pair_terms(a, b, goal_grid, cfg, register=False)
            if max(t[:3]) > cfg.match_max_cost:
                continue  # cheap gates first: registration only for plausible pairs
            t, reg = pair_terms(a, b, goal_grid, cfg, register=True)
            if max(t) > cfg.match_max_cost:
                continue
            cost[i, j] = float(np.mean(t))
            terms[i, j], regs[i, j] = t, reg
    if n <= m:
        assign = hungarian(cost)
        pairs = [(i, int(assign[i])) for i in range(n)]
    else:
        assign = hungarian(cost.T)
        pairs = [(int(assign[j]), j) for j in range(m)]
    pairs = [(i, j) for i, j in pairs if j >= 0 and i >= 0 and cost[i, j] < _INF]
    got_s = {i for i, _ in pairs}
    got_g = {j for _, j in pairs}
    missing = [i for i in range(n) if i not in got_s]
    extra = [j for j in range(m) if j not in got_g]
    if missing:
        raise MissingObjectError("not in the goal view: " + "; ".join(describe(start[i], "start", i) for i in missing)
                                 + (f" (goal objects left over: {len(extra)})" if extra else ""))
    if extra:
        raise ExtraObjectError("not in the start view: " + "; ".join(describe(goal[j], "goal", j) for j in extra))
    for i, j in pairs:
        alts = [cost[i, k] for k in range(m) if k != j] + [cost[k, j] for k in range(n) if k != i]
        alt = min(alts, default=_INF)
        if alt < _INF and alt - cost[i, j] < cfg.match_ambiguity_margin:
            raise AmbiguousMatchError(f"{describe(start[i], 'start', i)} fits {describe(goal[j], 'goal', j)} "
                                      f"(cost {cost[i, j]:.2f}) hardly better than another pairing (cost {alt:.2f})")
    out = tuple(Match(i, j, float(cost[i, j]), tuple(float(x) for x in terms[i, j]), regs[i, j]) for i, j in pairs)
    log.debug("associated %d objects, worst cost %.3f", len(out), max((x.cost for x in out), default=0.0))
    return Association(out)
