"""Synthetic top-down views for the perception tests (no sim, no open3d).

A dense point grid over a 0.30 x 0.20 m table (grey 140 at z = 0) with prisms on it;
a prism's top may carry a print (``tops[i]``: object-frame ``(K, 2)`` points to ``(K, 3)``
uint8 colours), ``gain`` scales every colour (a change of light), ``bevel`` lowers a
band along each outline (the mixed cells of a thin object's rim).
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import shapely

from remp_robot.config import PerceptionConfig
from remp_robot.perception.ortho import OrthoGrid, make_ortho
from remp_robot.perception.polygons import objects_from_labels
from remp_robot.perception.seg_depth import depth_labels

RES = 0.002
GRID = OrthoGrid.over(0.30, 0.20, RES)
TABLE_RGB = (140, 140, 140)
COLORS = [(200, 30, 40), (40, 180, 60), (50, 80, 220), (240, 220, 30), (150, 60, 160)]
L_SHAPE = np.array([[0, 0], [0.08, 0], [0.08, 0.03], [0.03, 0.03], [0.03, 0.06], [0, 0.06]]) + [0.01, -0.02]

Top = Callable[[np.ndarray], np.ndarray]


def rect(w, h):
    return np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])


def place(poly, pose):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.asarray(poly) @ np.array([[c, s], [-s, c]]) + np.asarray(pose[:2])


def to_local(xy, pose):
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = xy - np.asarray(pose[:2])
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


def printed_top(base, seed: int = 0) -> Top:
    """A book-cover-like print in the object frame: a colour block in one corner, a
    stripe and a line of dark marks (never symmetric)."""
    rng = np.random.default_rng(seed)
    block = np.array(COLORS[int(rng.integers(len(COLORS)))], np.uint8)
    bx, by = rng.uniform(0.0, 0.01), rng.uniform(0.0, 0.008)

    def top(xy: np.ndarray) -> np.ndarray:
        out = np.empty((len(xy), 3), np.uint8)
        out[:] = base
        out[(xy[:, 0] > bx) & (xy[:, 1] > by)] = block  # one corner block
        out[np.abs(xy[:, 0] + xy[:, 1] * 0.3 + 0.012) < 0.003] = (250, 250, 245)  # a stripe
        marks = (np.abs(xy[:, 1] + 0.006) < 0.0012) & (np.floor(xy[:, 0] / 0.002) % 2 == 0) & (xy[:, 0] < 0)
        out[marks] = (20, 20, 25)
        return out

    return top


def view_of(polys: Sequence[np.ndarray], heights=None, colors=None, poses=None, tops=None, gain: float = 1.0,
            bevel_m: float = 0.0, noise_m: float = 0.0, seed: int = 0, step: float = 0.001,
            table_rgb=TABLE_RGB):
    """The view of prisms over ``polys`` (workspace frame).  ``poses`` (the object frames,
    needed with ``tops``)."""
    n = len(polys)
    heights = heights or [0.05] * n
    colors = colors or COLORS[:n]
    xs, ys = np.meshgrid(np.arange(0, 0.30, step) + step / 2, np.arange(0, 0.20, step) + step / 2)
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    rgb = np.empty((len(pts), 3), np.uint8)
    rgb[:] = table_rgb
    P = shapely.points(pts[:, :2])
    for k, (poly, h, col) in enumerate(zip(polys, heights, colors)):
        shape = shapely.Polygon(poly)
        inside = shapely.contains(shape, P)
        pts[inside, 2] = h
        if tops is not None and tops[k] is not None:
            rgb[inside] = tops[k](to_local(pts[inside, :2], poses[k]))
        else:
            rgb[inside] = col
        if bevel_m > 0:
            rim = inside & ~shapely.contains(shape.buffer(-bevel_m), P)
            pts[rim, 2] = 0.4 * h
    if noise_m > 0:
        pts[:, 2] += np.random.default_rng(seed).normal(0, noise_m, len(pts))
    rgb = np.clip(rgb.astype(float) * gain, 0, 255).astype(np.uint8)
    return make_ortho(pts, rgb, GRID)


def objects_of(view, cfg: PerceptionConfig = PerceptionConfig()):
    seg = depth_labels(view, cfg)
    return objects_from_labels(view, seg.labels, seg.n, cfg.polygon_tolerance_m)
