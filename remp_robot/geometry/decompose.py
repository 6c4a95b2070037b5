"""Convex decomposition of a simple polygon (for simulating concave objects as what they are).

Constrained Delaunay triangles (shapely 2) merged greedily across shared diagonals
while the union stays convex (Hertel–Mehlhorn): at most four times the optimal number
of pieces, exact in area, and every piece convex.
"""
from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon


def _is_convex(poly: Polygon, tol: float) -> bool:
    return poly.convex_hull.area - poly.area <= tol


def convex_pieces(polygon: np.ndarray, tol: float = 1e-10) -> list[np.ndarray]:
    """Convex pieces ``[(k_i, 2) CCW vertex arrays]`` whose union is ``polygon`` ``(V, 2)``."""
    poly = Polygon(np.asarray(polygon, dtype=float))
    if _is_convex(poly, tol):
        return [np.asarray(shapely.get_coordinates(shapely.normalize(poly).exterior)[:-1][::-1])]
    tris = list(shapely.get_parts(shapely.constrained_delaunay_triangles(poly)))
    pieces: list[Polygon] = [t for t in tris if t.area > tol]
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                a, b = pieces[i], pieces[j]
                if a.intersection(b).length <= 1e-12:  # no shared edge
                    continue
                u = a.union(b)
                if u.geom_type == "Polygon" and _is_convex(u, tol):
                    pieces[i] = shapely.simplify(u, 1e-12)
                    pieces.pop(j)
                    merged = True
                    break
            if merged:
                break
    out = []
    for pc in pieces:
        ring = shapely.get_coordinates(shapely.geometry.polygon.orient(pc, 1.0).exterior)[:-1]
        out.append(np.asarray(ring))
    return out
