"""Placing object polygons at SE(2) poses, vectorised over many poses."""
from __future__ import annotations

import numpy as np
import shapely
from shapely import affinity


def place_vertices(local: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """World vertices of one polygon at many poses.

    local: ``(V, 2)`` object-frame vertices; poses: ``(k, 3)`` or ``(3,)``.
    Returns ``(k, V, 2)`` (or ``(V, 2)`` for a single pose): ``R(theta) p + (x, y)``.
    """
    poses = np.asarray(poses, dtype=float)
    single = poses.ndim == 1
    poses = np.atleast_2d(poses)
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    x = local[None, :, 0] * c[:, None] - local[None, :, 1] * s[:, None] + poses[:, 0:1]
    y = local[None, :, 0] * s[:, None] + local[None, :, 1] * c[:, None] + poses[:, 1:2]
    out = np.stack([x, y], axis=-1)
    return out[0] if single else out


def place_polygons(local: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Shapely polygons of one object at many poses, ``(k,)`` object array."""
    return shapely.polygons(place_vertices(local, np.atleast_2d(poses)))


def valid_polygon(points) -> shapely.Polygon:
    """The polygon of ``points`` ``(V, 2)``, repaired with ``buffer(0)`` when it is not valid."""
    poly = shapely.Polygon(points)
    return poly if poly.is_valid else poly.buffer(0)


def iou(a, b) -> np.ndarray:
    """Intersection over union of two (arrays of) polygons, elementwise."""
    inter = shapely.area(shapely.intersection(a, b))
    union = shapely.area(shapely.union(a, b))
    return np.where(union > 0, inter / np.maximum(union, 1e-300), 0.0)


def turn_displacement_m(polygon, angle_rad: float) -> float:
    """How far turning the footprint by ``angle_rad`` about its centroid moves its outline:
    the Hausdorff distance between the outline and the turned outline (m).  What a camera
    that sees only outlines has to tell the turn by."""
    base = valid_polygon(np.asarray(polygon, dtype=float))
    turned = affinity.rotate(base, float(angle_rad), origin=base.centroid, use_radians=True)
    return float(shapely.hausdorff_distance(base.exterior, turned.exterior))
