"""Where the two suction cups go on an object's top face.

A grasp is a centre point and a cup-axis angle in the object's frame.  Both cup discs
(radius ``r``, centres ``spacing`` apart) must lie inside the footprint with a
clearance; among the grasps that fit, the one nearest the footprint's centroid wins
(least torque when dragging), then the one with the most clearance.  Vectorised over
candidate centres and angles.

:func:`grasp_candidates` ranks every grasp that fits; :func:`choose_grasps` keeps the
best few that put the cups on clearly different spots (another try after a cup did not
seal must not press on the same spot again).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from remp_robot.geometry.footprint import valid_polygon

MIN_CLEARANCE_M = 0.002  # cup rim to footprint edge: pose error of perception and arm
ALTERNATIVE_SEPARATION_M = 0.003  # an alternative grasp moves a cup at least this far


@dataclass(frozen=True)
class Grasp:
    """Cup-pair centre ``(x, y)`` and axis angle ``phi`` (rad) in the object frame;
    ``clearance_m``: the smallest distance from a cup's rim to the footprint's edge."""

    x: float
    y: float
    phi: float
    clearance_m: float

    def cups(self, spacing: float) -> np.ndarray:
        """``(2, 2)`` cup centres (A, B) in the object frame."""
        d = np.array([math.cos(self.phi), math.sin(self.phi)]) * spacing / 2
        c = np.array([self.x, self.y])
        return np.stack([c + d, c - d])

    def cup_shift(self, other: Grasp, spacing: float) -> float:
        """How far the cups move from this grasp to ``other``: the larger of the two cup
        displacements, with the cups paired the way that moves them least (the cups are
        interchangeable)."""
        a, b = self.cups(spacing), other.cups(spacing)
        straight = np.linalg.norm(a - b, axis=1).max()
        swapped = np.linalg.norm(a - b[::-1], axis=1).max()
        return float(min(straight, swapped))


def grasp_candidates(polygon: np.ndarray, spacing: float, radius: float, min_clearance: float = MIN_CLEARANCE_M,
                     both_cups: bool = True) -> list[Grasp]:
    """Every grasp of footprint ``polygon`` ``(V, 2)`` that fits, best first (nearest the
    centroid, then widest); ``[]`` when none fits."""
    poly = valid_polygon(np.asarray(polygon, dtype=float))
    if poly.is_empty or poly.geom_type != "Polygon":
        return []
    boundary = poly.exterior
    centroid = np.array(poly.centroid.coords[0])
    minx, miny, maxx, maxy = poly.bounds
    step = max(0.002, min(maxx - minx, maxy - miny) / 12)
    gx, gy = np.meshgrid(np.arange(minx, maxx + step, step), np.arange(miny, maxy + step, step))
    centres = np.column_stack([gx.ravel(), gy.ravel()])
    label = np.array(shapely.get_coordinates(shapely.maximum_inscribed_circle(poly, 1e-4))[0])
    centres = np.vstack([centroid, label, centres])
    inside = shapely.contains_xy(poly, centres[:, 0], centres[:, 1])
    centres = centres[inside]
    phis = np.radians(np.arange(0.0, 180.0, 5.0))
    half = spacing / 2 if both_cups else 0.0
    d = np.stack([np.cos(phis), np.sin(phis)], axis=1) * half  # (P, 2)
    a = centres[:, None, :] + d[None, :, :]
    b = centres[:, None, :] - d[None, :, :]
    pts = np.concatenate([a, b], axis=0).reshape(-1, 2)
    ins = shapely.contains_xy(poly, pts[:, 0], pts[:, 1]).reshape(2, len(centres), len(phis))
    dist = shapely.distance(shapely.points(pts), boundary).reshape(2, len(centres), len(phis))
    clearance = np.where(ins.all(axis=0), dist.min(axis=0) - radius, -np.inf)
    ok = clearance >= min_clearance
    if not ok.any():
        return []
    off = np.linalg.norm(centres - centroid, axis=1)[:, None] * np.ones((1, len(phis)))
    score = np.where(ok, off - 1e-3 * clearance, np.inf)  # nearest the centroid, then widest
    ii, jj = np.nonzero(ok)
    order = np.argsort(score[ii, jj], kind="stable")
    return [Grasp(float(centres[i, 0]), float(centres[i, 1]), float(phis[j]), float(clearance[i, j]))
            for i, j in zip(ii[order], jj[order])]


def choose_grasps(polygon: np.ndarray, spacing: float, radius: float, n: int = 4,
                  min_clearance: float = MIN_CLEARANCE_M, both_cups: bool = True,
                  separation_m: float = ALTERNATIVE_SEPARATION_M) -> list[Grasp]:
    """Up to ``n`` grasps, best first, each moving a cup at least ``separation_m`` from
    every earlier one (:meth:`Grasp.cup_shift`); fewer where the face has no room for more."""
    out: list[Grasp] = []
    for g in grasp_candidates(polygon, spacing, radius, min_clearance, both_cups):
        if all(g.cup_shift(h, spacing) >= separation_m for h in out):
            out.append(g)
            if len(out) == n:
                break
    return out

