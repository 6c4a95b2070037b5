"""Register a known footprint to a new observation: the pose of the known object frame.

Given the polygon of an object in its own frame (from the case, or from a first view's
:attr:`PerceivedObject.polygon_local`) and a mask of it in a new top-down view, find the
SE(2) pose ``[x, y, theta]`` that places the polygon onto the mask:

1. the polygon's rotational symmetries are found (:func:`rotational_symmetry`), so only
   ``2 pi / order`` of angles need searching;
2. coarse search: every ``registration_step_rad``, the polygon's centroid on the mask's
   centroid, scored by the mean absolute signed distance (of the mask's boundary) at
   points sampled along the polygon's edges -- all candidates at once (vectorised);
3. refinement of the best few by a shrinking pattern search over (x, y, theta);
4. candidates the outline hardly tells apart (within ``flip_tie_px`` of the best score:
   a nearly symmetric footprint turned by its near-symmetry) are settled by the top's
   appearance when one is given and it has something to compare
   (:mod:`~remp_robot.perception.appearance`: print, colour blocks); else, with a prior,
   near-ties (within ``tie_px``; for a goal, those within ``flip_tie_px`` whose turn
   hardly moves the footprint) go to the candidate nearest it; else the best score wins;
5. the symmetric equivalent nearest ``prior`` (or nearest theta = 0) is returned, so a
   symmetric object gets a stable theta.

Symmetry here is strict (:data:`STRICT_SYMMETRY_TOL`): a footprint that is only nearly
symmetric is searched over the full turn, so its flips are candidates to be settled,
not equivalents to be folded.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
from shapely import affinity

from remp_robot.geometry.footprint import place_vertices, turn_displacement_m, valid_polygon
from remp_robot.model.pose import wrap_angle
from remp_robot.perception.appearance import TopAppearance, bilinear
from remp_robot.perception.ortho import OrthoGrid
from remp_robot.perception.polygons import PerceivedObject, area_centroid, ccw, mask_polygon

log = logging.getLogger(__name__)

TWO_PI = 2.0 * np.pi
STRICT_SYMMETRY_TOL = 0.002  # share of the area a turn may change for the footprint to be symmetric
FLIP_TIE_PX = 0.6
# a turn the outline fits about as well (``FLIP_TIE_PX``) that moves the seen outline at most
# this far is read at the smallest turn from the prior, since either reading then places the
# footprint within the position tolerance (5 mm) of the goal's: on the 40 paper cases' views
# (plain and thin) a turn moved the true outline up to 2.0 mm more than the seen one.  A
# turn that moves it farther is the outline's to tell, and the best fit stands: there it was
# right for every object whose true outline the turn moves by more than 1.6 mm
FLIP_FOOTPRINT_M = 0.0025
# a top whose mean-free, trend-free Lab samples vary less than this (mean Lab distance) has no
# print to compare: plain sim tops measure 0.9-6.3 (sensor noise, shading a plane cannot
# take off), printed ones 9.6-39 (paper cases, five appearances); below it a cost would
# compare noise, and a flip or a look-alike test would follow the noise
APPEARANCE_MIN_CONTRAST = 7.0
APPEARANCE_MARGIN = 1.5


@dataclass(frozen=True)
class Registration:
    """pose: ``(3,)`` of the known object frame in the workspace (m, rad).
    error_m: mean distance between the placed polygon's outline and the mask's outline.
    iou: of the placed polygon with the mask's outline.  symmetry: rotational order
    of the polygon (1 = none); poses ``2 pi / symmetry`` apart place the same footprint."""

    pose: np.ndarray
    error_m: float
    iou: float
    symmetry: int
    settled_by: str = "shape"  # "shape", "prior" or "appearance": what chose among near-ties
    appearance_cost: float = float("nan")
    #: the outline fits as well (within ``flip_tie_px``) at another turn and no print settled
    #: which: the angle is a reading the camera cannot confirm, only the footprint is
    turn_ambiguous: bool = False
    #: how much worse (mean pixels) the outline fits at the best other turn within
    #: ``flip_tie_px`` than at the best turn (nan: no such turn)
    rival_gap_px: float = float("nan")


def rotational_symmetry(poly: np.ndarray, tol: float = 0.01, max_order: int = 12) -> int:
    """Largest ``n <= max_order`` such that rotating ``poly`` ``(V, 2)`` by ``2 pi / n``
    about its centroid changes at most ``tol`` of its area (symmetric difference)."""
    P = valid_polygon(poly)
    c = area_centroid(np.asarray(poly, dtype=float))
    a = P.area
    for n in range(max_order, 1, -1):
        Q = affinity.rotate(P, 360.0 / n, origin=(c[0], c[1]))
        if P.symmetric_difference(Q).area <= tol * a:
            return n
    return 1


def sample_outline(poly: np.ndarray, spacing: float) -> np.ndarray:
    """Points ``(M, 2)`` every ``spacing`` along the closed outline of ``poly``."""
    a, b = poly, np.roll(poly, -1, axis=0)
    seg = np.linalg.norm(b - a, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, cum[-1], spacing) + 0.5 * spacing
    i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    t = ((s - cum[i]) / np.maximum(seg[i], 1e-12))[:, None]
    return a[i] + t * (b[i] - a[i])


def signed_distance(mask: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 signed distance in pixels to the mask's outline, zero on the
    centres of its boundary cells, negative inside."""
    m = mask.astype(np.uint8)
    d_out = cv2.distanceTransform(1 - m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    d_in = cv2.distanceTransform(m, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.where(m > 0, 1.0 - d_in, d_out).astype(np.float32)


def frame_pose(C: np.ndarray, th: float, c_local: np.ndarray) -> np.ndarray:
    """``[x, y, th]`` of the frame that puts the object-frame point ``c_local`` at ``C``, turned by ``th``."""
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    t = C - R @ c_local
    return np.array([t[0], t[1], th])


class _Scorer:
    """Mean |signed distance| (pixels) of outline samples placed at many (cx, cy, theta)."""

    def __init__(self, samples_c: np.ndarray, sdf: np.ndarray, origin_px: np.ndarray, res: float,
                 truncate_px: float | None = None):
        self.s = samples_c  # (M, 2) outline samples relative to the polygon centroid, metres
        self.sdf = sdf
        self.origin = origin_px  # (u, v) of the sdf's [0, 0] cell on the grid
        self.res = res
        self.cap = np.inf if truncate_px is None else float(truncate_px)

    def __call__(self, C: np.ndarray, th: np.ndarray) -> np.ndarray:
        uv = place_vertices(self.s, np.column_stack([C, th])) / self.res - 0.5 - self.origin
        return np.minimum(np.abs(bilinear(self.sdf, uv)), self.cap).mean(axis=1)


def _refine(score: _Scorer, C: np.ndarray, th: float, step_xy: float, step_th: float,
            min_xy: float, min_th: float, max_iter: int = 60) -> tuple[np.ndarray, float, float]:
    g = np.array([-1.0, 0.0, 1.0])
    dx, dy, dt = (a.ravel() for a in np.meshgrid(g, g, g, indexing="ij"))
    best = float(score(C[None], np.array([th]))[0])
    for _ in range(max_iter):
        Cs = C[None] + np.stack([dx * step_xy, dy * step_xy], axis=1)
        ths = th + dt * step_th
        sc = score(Cs, ths)
        k = int(np.argmin(sc))
        if sc[k] < best - 1e-9:
            best, C, th = float(sc[k]), Cs[k], float(ths[k])
        else:
            step_xy *= 0.5
            step_th *= 0.5
            if step_xy < min_xy and step_th < min_th:
                break
    return C, th, best


def _angle_gap(a: float, b: float, period: float) -> float:
    return abs((a - b + period / 2) % period - period / 2)


def register_mask(known_local: np.ndarray, mask: np.ndarray, grid: OrthoGrid, offset_px: tuple[int, int] = (0, 0),
                  prior: np.ndarray | None = None, step_rad: float = 0.05, symmetry: int | None = None,
                  top_k: int = 4, tie_px: float = 0.15, appearance: TopAppearance | None = None,
                  target_lab: np.ndarray | None = None, flip_tie_px: float = FLIP_TIE_PX,
                  starts: tuple[np.ndarray, ...] = (), truncate_px: float | None = None,
                  flips_to_prior: bool = False, flip_footprint_m: float = FLIP_FOOTPRINT_M) -> Registration:
    """Register ``known_local`` ``(V, 2)`` (object frame, metres) to a bool ``mask`` whose
    ``[0, 0]`` cell is grid cell ``offset_px`` = ``(col, row)``; see the module docstring.

    ``prior``: ``(3,)`` pose; among symmetric equivalents the one nearest it is returned,
    and among candidates scoring within ``tie_px`` of the best (a nearly symmetric
    footprint) too, unless the appearance settles them.  ``appearance`` (the known top)
    with ``target_lab`` (``(H, W, 3)`` Lab over the same cells as ``mask``) settles
    candidates within ``flip_tie_px``.  ``starts``: more poses ``(3,)`` of the known frame
    to refine from (e.g. the expected pose).  ``truncate_px``: cap each outline sample's
    distance (a touching neighbour hides part of the outline).  ``flips_to_prior``: turns
    the outline hardly tells apart (within ``flip_tie_px``) that no print settled go to
    the one nearest ``prior`` too (a goal registered from a start: the smallest turn, right
    whichever reading is true, since both place the same footprint) when they move the
    outline by at most ``flip_footprint_m`` (:func:`turn_displacement_m`); a turn that moves
    it farther is the outline's to tell, and the best fit stands.
    """
    poly = ccw(np.asarray(known_local, dtype=float))
    res = grid.resolution_m
    n_sym = rotational_symmetry(poly, tol=STRICT_SYMMETRY_TOL) if symmetry is None else int(symmetry)
    c_t = area_centroid(poly)
    samples = sample_outline(poly, 0.5 * res) - c_t
    radius = float(np.linalg.norm(poly - c_t, axis=1).max())
    pad = int(np.ceil(radius / res)) + 4
    m = np.pad(mask.astype(bool), pad)
    sdf = signed_distance(m)
    origin = np.array([offset_px[0] - pad, offset_px[1] - pad], dtype=float)
    score = _Scorer(samples, sdf, origin, res, truncate_px)
    rows, cols = np.nonzero(m)
    if len(rows) == 0:
        raise ValueError("empty mask")
    C0 = grid.to_workspace(np.array([cols.mean(), rows.mean()]) + origin)
    # a top with print to compare is searched over the full turn even when its outline is
    # symmetric: the print says which way round it lies (a book's cover, not just its box)
    use_app = appearance is not None and target_lab is not None and appearance.contrast >= APPEARANCE_MIN_CONTRAST
    period = TWO_PI if use_app else TWO_PI / n_sym
    ths = np.arange(0.0, period, step_rad)
    sc = score(np.repeat(C0[None], len(ths), axis=0), ths)
    # the best few local minima (circularly) of the coarse scores
    is_min = (sc <= np.roll(sc, 1)) & (sc <= np.roll(sc, -1))
    cand = np.flatnonzero(is_min) if is_min.any() else np.arange(len(ths))
    cand = cand[np.argsort(sc[cand])][:top_k]
    refined = [_refine(score, C0.copy(), float(ths[k]), res, step_rad, 0.01 * res, 1e-4) for k in cand]
    for st in starts:  # from a given pose of the known frame: its centroid and turn
        refined.append(_refine(score, place_vertices(c_t[None], st)[0], float(st[2]), res, step_rad, 0.01 * res, 1e-4))
    best = min(refined, key=lambda r: r[2])
    settled, app_cost = "shape", float("nan")
    close = [r for r in refined if r[2] <= best[2] + flip_tie_px]
    rivals = [r for r in close if _angle_gap(r[1], best[1], period) > 0.2]
    gap = min(r[2] for r in rivals) - best[2] if rivals else float("nan")
    if rivals and use_app:
        costs = appearance.costs(np.array([frame_pose(C, th, c_t) for C, th, _ in close]), target_lab, grid, offset_px)
        k = int(np.argmin(costs))
        others = [costs[j] for j, r in enumerate(close) if _angle_gap(r[1], close[k][1], period) > 0.2]
        if others and min(others) - costs[k] > APPEARANCE_MARGIN:
            best, settled, app_cost = close[k], "appearance", float(costs[k])
    ref = 0.0 if prior is None else float(prior[2])
    # the near-ties whose footprint the turn hardly moves: readings no outline can confirm
    same_footprint = [r for r in rivals if turn_displacement_m(poly, r[1] - best[1]) <= flip_footprint_m]
    ambiguous = bool(same_footprint) and settled != "appearance"
    fit = best[2]  # how well the outline fits at all, whichever near-tie is kept
    if prior is not None and settled == "shape":
        # a nearly symmetric footprint fits well at several angles: within ``tie_px`` of
        # the best score, the candidate nearest the prior wins; with ``flips_to_prior``,
        # among those within ``flip_tie_px`` that place about the same footprint (a turn
        # that moves it farther is the outline's to tell however close the scores)
        near = [best, *same_footprint] if flips_to_prior else [r for r in refined if r[2] <= best[2] + tie_px]
        pick = min(near, key=lambda r: _angle_gap(r[1], ref, period))
        if pick is not best:
            best, settled = pick, "prior"
    C, th, s = best
    # the symmetric equivalent nearest the prior (or theta = 0), unless the print chose
    if n_sym > 1 and settled != "appearance":
        period = TWO_PI / n_sym
        th = ref + float((th - ref + period / 2) % period - period / 2)
    pose = frame_pose(C, float(wrap_angle(th)), c_t)
    iou = _outline_iou(poly, pose, m, origin, grid)
    error = fit if flips_to_prior else s  # a pairing's cost is the outline's fit, not the reading kept
    return Registration(pose, float(error) * res, iou, n_sym, settled, app_cost, ambiguous, float(gap))


def _outline_iou(poly: np.ndarray, pose: np.ndarray, m: np.ndarray, origin: np.ndarray, grid: OrthoGrid) -> float:
    """IoU of the placed polygon with the mask's outline (through its boundary cells' centres)."""
    outline = mask_polygon(m, grid, 0.0, (int(origin[0]), int(origin[1])))
    if outline is None:
        return 0.0
    placed, seen = valid_polygon(place_vertices(poly, pose)), valid_polygon(outline)
    union = placed.union(seen).area
    return float(placed.intersection(seen).area / union) if union > 0 else 0.0


def register_object(known_local: np.ndarray, obj: PerceivedObject, grid: OrthoGrid,
                    prior: np.ndarray | None = None, step_rad: float = 0.05,
                    symmetry: int | None = None, appearance: TopAppearance | None = None,
                    flip_tie_px: float = FLIP_TIE_PX, flips_to_prior: bool = False,
                    flip_footprint_m: float = FLIP_FOOTPRINT_M) -> Registration:
    """:func:`register_mask` on a perceived object's mask (and its colours, with ``appearance``)."""
    return register_mask(known_local, obj.mask, grid, (obj.bbox_px[0], obj.bbox_px[1]), prior, step_rad, symmetry,
                         appearance=appearance, target_lab=obj.top_lab, flip_tie_px=flip_tie_px,
                         flips_to_prior=flips_to_prior, flip_footprint_m=flip_footprint_m)
