"""Masks to objects: OpenCV contours, polygons, a canonical SE(2) pose, height and colour.

Canonical object frame of a perceived object: origin at the mask's area centroid, x axis
along the long side of the contour's minimum-area rectangle (theta in ``[-pi/2, pi/2)``).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from remp_robot.perception.ortho import OrthoGrid, OrthoView

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PerceivedObject:
    """One object seen from above.

    polygon: ``(V, 2)`` workspace frame, metres, counter-clockwise.
    polygon_local: ``(V, 2)`` the same outline in the object's canonical frame
      (``polygon = R(theta) polygon_local + (x, y)``).
    pose: ``(3,)`` ``[x, y, theta]`` of the canonical frame (metres, radians).
    height_m: median height of the top face above the table.
    color: ``"#rrggbb"``, mean colour of the top face.
    area_m2: mask area (cells times cell area).
    bbox_px: ``(col0, row0, col1, row1)`` of the mask on the view's grid, end exclusive.
    mask: ``(row1 - row0, col1 - col0)`` bool, the mask inside ``bbox_px``.
    label: the segmenter's label.
    lab: ``(3,)`` CIE Lab of the top's mean colour white-balanced on the table (the table
      is the grey card: a change of light moves every colour alike), for matching.
    top_lab: ``(row1 - row0, col1 - col0, 3)`` float32 CIE Lab (white-balanced) of the view inside
      ``bbox_px``: what the top looks like (print, colour blocks), for telling apart the
      turns of a nearly symmetric outline (:mod:`~remp_robot.perception.appearance`).
    contour_local: ``(K, 2)`` the smoothed contour before simplification, object frame.
    """

    polygon: np.ndarray
    polygon_local: np.ndarray
    pose: np.ndarray
    height_m: float
    color: str
    area_m2: float
    bbox_px: tuple[int, int, int, int]
    mask: np.ndarray
    label: int
    lab: np.ndarray
    top_lab: np.ndarray | None = None
    contour_local: np.ndarray | None = None

    @property
    def outline_local(self) -> np.ndarray:
        """The outline to register with: the dense contour (not simplified, so the small
        asymmetries that tell a turn of a nearly symmetric object survive) when there is one."""
        return self.polygon_local if self.contour_local is None else self.contour_local

    def to_json(self) -> dict:
        """The ``perceive --json`` entry: polygon, pose, height_m, color (+ area_m2)."""
        return {"polygon": [[round(float(x), 6), round(float(y), 6)] for x, y in self.polygon],
                "pose": [round(float(v), 6) for v in self.pose],
                "height_m": round(float(self.height_m), 5), "color": self.color,
                "area_m2": round(float(self.area_m2), 7)}


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area of ``(V, 2)``; positive when counter-clockwise."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def ccw(poly: np.ndarray) -> np.ndarray:
    """``poly`` in counter-clockwise order."""
    return poly if signed_area(poly) >= 0 else poly[::-1].copy()


def area_centroid(poly: np.ndarray) -> np.ndarray:
    """Area centroid ``(2,)`` of a simple polygon ``(V, 2)``."""
    x, y = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cr = x * y1 - x1 * y
    a = cr.sum() / 2.0
    if abs(a) < 1e-15:
        return poly.mean(axis=0)
    return np.array([((x + x1) * cr).sum(), ((y + y1) * cr).sum()]) / (6.0 * a)


def mask_contour(mask: np.ndarray) -> np.ndarray | None:
    """The largest outer contour of a bool mask, ``(K, 2)`` float ``(u, v)`` pixel centres."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    c = max(contours, key=cv2.contourArea)
    return c[:, 0, :].astype(np.float64)


def mask_polygon(mask: np.ndarray, grid: OrthoGrid, tolerance_m: float, offset_px: tuple[int, int] = (0, 0)
                 ) -> np.ndarray | None:
    """The outline of ``mask`` as a CCW workspace polygon ``(V, 2)`` (metres).

    The contour runs through the centres of the mask's boundary cells (a cell is in the
    mask when any point of the object falls in it, so the true edge lies on average at
    the boundary cell's centre); Douglas-Peucker with ``tolerance_m`` simplifies it.
    ``offset_px`` = ``(col0, row0)`` of the mask inside the grid.
    """
    c = mask_contour(mask)
    if c is None or len(c) < 3:
        return None
    tol_px = tolerance_m / grid.resolution_m
    if len(c) >= 12:
        # a circular 3-tap smoothing takes the corners off the cell staircase, so that the
        # simplification does not pick its outermost points (an outward bias)
        c = (np.roll(c, 1, axis=0) + 2 * c + np.roll(c, -1, axis=0)) / 4.0
    if tol_px > 0:
        c = cv2.approxPolyDP(c.astype(np.float32).reshape(-1, 1, 2), tol_px, True)[:, 0, :].astype(np.float64)
    if len(c) < 3:
        return None
    poly = grid.to_workspace(c + np.asarray(offset_px, dtype=float))
    return ccw(poly)


def canonical_pose(poly: np.ndarray, centroid: np.ndarray | None = None) -> np.ndarray:
    """``[x, y, theta]``: ``centroid`` (default: the polygon's area centroid) and the
    direction of the long side of the minimum-area rectangle, theta in ``[-pi/2, pi/2)``."""
    (_, _), (w, h), ang = cv2.minAreaRect(poly.astype(np.float32))
    theta = np.radians(ang)
    if h > w:
        theta += np.pi / 2
    theta = (theta + np.pi / 2) % np.pi - np.pi / 2
    c = area_centroid(poly) if centroid is None else centroid
    return np.array([c[0], c[1], theta])


def to_local(poly: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Workspace polygon ``(V, 2)`` into the frame of ``pose`` (inverse of placing it)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = poly - pose[:2]
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


def hex_color(rgb: np.ndarray) -> str:
    r, g, b = (int(v) for v in np.clip(np.round(rgb), 0, 255))
    return f"#{r:02x}{g:02x}{b:02x}"


TABLE_GREY = 150.0


def table_gain(view: OrthoView, labels: np.ndarray | None = None) -> np.ndarray:
    """``(3,)`` per-channel gains that make the table's median colour a neutral grey
    (:data:`TABLE_GREY`): cells at table height outside every label.  Ones when too few."""
    tab = view.table_cells()
    if labels is not None:
        tab &= labels == 0
    if tab.sum() < 50:
        return np.ones(3)
    ref = np.median(view.color[tab].astype(float), axis=0)
    return np.clip(TABLE_GREY / np.maximum(ref, 1.0), 0.25, 4.0)


def balanced_lab(rgb: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """CIE Lab (float32) of ``(..., 3)`` RGB after the table's white balance ``gain``."""
    bal = np.clip(np.asarray(rgb, np.float32) * gain.astype(np.float32), 0, 255) / np.float32(255.0)
    shp = bal.shape
    return cv2.cvtColor(bal.reshape(-1, 1, 3), cv2.COLOR_RGB2LAB).reshape(shp)


def make_object(view: OrthoView, mask: np.ndarray, label: int, tolerance_m: float,
                gain: np.ndarray | None = None) -> PerceivedObject | None:
    """A :class:`PerceivedObject` from a full-grid bool ``mask`` (None if it has no outline).
    ``gain``: the table's white balance (:func:`table_gain`; default: of this view)."""
    gain = table_gain(view) if gain is None else gain
    grid = view.grid
    rows, cols = np.nonzero(mask)
    if len(rows) < 3:
        return None
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    sub = mask[r0:r1, c0:c1]
    poly = mask_polygon(sub, grid, tolerance_m, (int(c0), int(r0)))
    if poly is None:
        return None
    centroid = grid.to_workspace(np.array([cols.mean(), rows.mean()]))
    pose = canonical_pose(poly, centroid)
    # top face: the mask eroded by one cell (away from side walls and mixed edge cells)
    core = cv2.erode(sub.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    if core.sum() < 5:
        core = sub
    hs = view.mean_height[r0:r1, c0:c1][core]
    hs = hs[np.isfinite(hs)]
    height = float(np.median(hs)) if len(hs) else float("nan")
    top = core & (np.nan_to_num(view.height[r0:r1, c0:c1], nan=0.0) > height - 0.005)
    if top.sum() < 5:
        top = core
    rgb = view.color[r0:r1, c0:c1][top].astype(float).mean(axis=0)
    lab = balanced_lab(rgb, gain)
    top_lab = balanced_lab(view.color[r0:r1, c0:c1], gain)
    dense = mask_polygon(sub, grid, 0.0, (int(c0), int(r0)))
    return PerceivedObject(poly, to_local(poly, pose), pose, height, hex_color(rgb),
                           float(len(rows)) * grid.resolution_m**2, (int(c0), int(r0), int(c1), int(r1)),
                           sub.copy(), int(label), lab.astype(float), top_lab,
                           None if dense is None else to_local(dense, pose))


def objects_from_labels(view: OrthoView, labels: np.ndarray, n: int, tolerance_m: float) -> list[PerceivedObject]:
    """One :class:`PerceivedObject` per label 1..n, in label order."""
    out = []
    gain = table_gain(view, labels)
    for k in range(1, n + 1):
        o = make_object(view, labels == k, k, tolerance_m, gain)
        if o is None:
            log.warning("label %d has no usable outline; dropped", k)
            continue
        out.append(o)
    return out
