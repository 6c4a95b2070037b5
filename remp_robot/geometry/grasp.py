"""Where the two suction cups go on an object's top face.

A grasp is a centre point and a cup-axis angle in the object's frame.  Both cup discs
(radius ``r``, centres ``spacing`` apart) must lie inside the footprint with a
clearance; among the grasps that fit, the one nearest the footprint's centroid wins
(least torque when dragging), then the one with the most clearance.  Vectorised over
candidate centres and angles.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon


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


def choose_grasp(polygon: np.ndarray, spacing: float, radius: float, min_clearance: float = 0.002,
                 both_cups: bool = True) -> Grasp | None:
    """The best grasp of footprint ``polygon`` ``(V, 2)``, or ``None`` when none fits."""
    poly = Polygon(np.asarray(polygon, dtype=float))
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
        return None
    off = np.linalg.norm(centres - centroid, axis=1)[:, None] * np.ones((1, len(phis)))
    score = np.where(ok, off - 1e-3 * clearance, np.inf)  # nearest the centroid, then widest
    i, j = np.unravel_index(int(np.argmin(score)), score.shape)
    return Grasp(float(centres[i, 0]), float(centres[i, 1]), float(phis[j]), float(clearance[i, j]))
