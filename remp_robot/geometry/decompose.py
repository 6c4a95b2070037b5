"""Convex decomposition of a simple polygon (for simulating concave objects as what they are).

Constrained Delaunay triangles (shapely 2) merged greedily across shared diagonals
while the union stays convex (Hertel–Mehlhorn): at most four times the optimal number
of pieces, exact in area, and every piece convex.
"""
from __future__ import annotations

import itertools

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient


def _is_convex(poly: Polygon, tol: float) -> bool:
    return poly.convex_hull.area - poly.area <= tol


def convex_pieces(polygon: np.ndarray, tol: float = 1e-10) -> list[np.ndarray]:
    """Convex pieces ``[(k_i, 2) CCW vertex arrays]`` whose union is ``polygon`` ``(V, 2)``."""
    poly = Polygon(np.asarray(polygon, dtype=float))
    if _is_convex(poly, tol):
        return [np.asarray(shapely.get_coordinates(shapely.normalize(poly).exterior)[:-1][::-1])]
    tris = list(shapely.get_parts(shapely.constrained_delaunay_triangles(poly)))
    pieces: list[Polygon] = [t for t in tris if t.area > tol]
    while True:  # merge the first pair sharing an edge whose union is convex, until none is left
        for i, j in itertools.combinations(range(len(pieces)), 2):
            a, b = pieces[i], pieces[j]
            if a.intersection(b).length <= 1e-12:  # no shared edge
                continue
            u = a.union(b)
            if u.geom_type == "Polygon" and _is_convex(u, tol):
                pieces[i] = shapely.simplify(u, 1e-12)
                pieces.pop(j)
                break
        else:
            break
    return [np.asarray(shapely.get_coordinates(orient(pc, 1.0).exterior)[:-1]) for pc in pieces]  # CCW
