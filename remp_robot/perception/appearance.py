"""What an object's top looks like, in its own frame: for settling turns the outline cannot.

A nearly symmetric outline (a book, a tray) fits a view about as well turned by pi as
not; its top's print does not.  :func:`sample_top` takes CIE Lab samples on a grid of
points inside the outline (kept ``inset_m`` away from it, clear of mixed edge cells),
in the object's frame; :meth:`TopAppearance.costs` compares them with another view at
many candidate poses at once.  Each sample set has its mean and its linear trend over
the top taken off before comparing (a change of light shifts every colour alike; the
shading of a flat top, a gradient fixed to the camera and the lamp, is no print), and
each sample's difference is capped (specular spots, a neighbour's edge).  ``contrast``
says how much there is to compare: a plain top has none, and then the cost cannot tell
candidates apart (and must not: a gradient would favour the turn that lines it up).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from remp_robot.geometry.footprint import place_vertices, valid_polygon
from remp_robot.perception.ortho import OrthoGrid

CAP = 40.0
MAX_SAMPLES = 1500


@dataclass(frozen=True, eq=False)
class TopAppearance:
    """points_local: ``(K, 2)`` object-frame points (m); lab: ``(K, 3)`` their colours with
    mean and linear trend taken off; contrast: mean Lab distance of those from zero."""

    points_local: np.ndarray
    lab: np.ndarray
    contrast: float

    def costs(self, poses: np.ndarray, lab_img: np.ndarray, grid: OrthoGrid, offset_px: tuple[int, int] = (0, 0)
              ) -> np.ndarray:
        """``(M,)``: mean capped Lab difference (mean-free) between these samples and
        ``lab_img`` (``(H, W, 3)``, its ``[0, 0]`` at grid cell ``offset_px``) with the
        object at each of ``poses`` ``(M, 3)``."""
        poses = np.atleast_2d(poses)
        if len(self.points_local) == 0:
            return np.zeros(len(poses))
        b = _detrend(self.points_local, sample_lab(lab_img, place_vertices(self.points_local, poses), grid,
                                                   offset_px))  # (M, K, 3)
        d = np.minimum(np.linalg.norm(b - self.lab[None], axis=-1), CAP)
        return d.mean(axis=1)


def _detrend(points: np.ndarray, lab: np.ndarray) -> np.ndarray:
    """``(..., K, 3)`` minus its least-squares fit ``a + b x + c y`` over the ``(K, 2)`` points."""
    A = np.column_stack([np.ones(len(points)), points[:, 0], points[:, 1]])
    coef = np.linalg.lstsq(A, np.moveaxis(lab, -2, 0).reshape(len(A), -1), rcond=None)[0]
    fit = (A @ coef).reshape((len(A),) + lab.shape[:-2] + lab.shape[-1:])
    return lab - np.moveaxis(fit, 0, -2)


def bilinear(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample ``img`` ``(H, W)`` or ``(H, W, C)`` at continuous ``(..., 2)`` ``(u, v)`` (clamped to the image)."""
    h, w = img.shape[:2]
    u = np.clip(uv[..., 0], 0.0, w - 1.001)
    v = np.clip(uv[..., 1], 0.0, h - 1.001)
    u0, v0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
    fu, fv = u - u0, v - v0
    if img.ndim == 3:
        fu, fv = fu[..., None], fv[..., None]
    return ((img[v0, u0] * (1 - fu) + img[v0, u0 + 1] * fu) * (1 - fv)
            + (img[v0 + 1, u0] * (1 - fu) + img[v0 + 1, u0 + 1] * fu) * fv)


def sample_lab(lab_img: np.ndarray, xy: np.ndarray, grid: OrthoGrid, offset_px: tuple[int, int]) -> np.ndarray:
    """Bilinear samples ``(..., 3)`` of ``lab_img`` at workspace points ``(..., 2)``."""
    return bilinear(lab_img, grid.to_image(xy) - np.asarray(offset_px, dtype=float))


def inner_points(polygon_local: np.ndarray, spacing_m: float, inset_m: float, max_points: int = MAX_SAMPLES
                 ) -> np.ndarray:
    """A regular grid of points ``(K, 2)`` inside ``polygon_local`` shrunk by ``inset_m``
    (thinned evenly to at most ``max_points``)."""
    P = valid_polygon(polygon_local)
    inner = P.buffer(-inset_m)
    if inner.is_empty:
        inner = P
    x0, y0, x1, y1 = inner.bounds
    xs, ys = np.meshgrid(np.arange(x0, x1, spacing_m) + spacing_m / 2, np.arange(y0, y1, spacing_m) + spacing_m / 2)
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
    pts = pts[shapely.contains_xy(inner, pts[:, 0], pts[:, 1])]
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(int)]
    return pts


def sample_top(polygon_local: np.ndarray, pose: np.ndarray, lab_img: np.ndarray, grid: OrthoGrid,
               offset_px: tuple[int, int] = (0, 0), inset_m: float | None = None) -> TopAppearance:
    """The top's appearance: ``polygon_local`` placed at ``pose`` on ``lab_img``."""
    res = grid.resolution_m
    pts = inner_points(np.asarray(polygon_local, float), res, 2.0 * res if inset_m is None else inset_m)
    if len(pts) == 0:
        return TopAppearance(pts, np.zeros((0, 3)), 0.0)
    lab = _detrend(pts, sample_lab(lab_img, place_vertices(pts, np.asarray(pose, float)), grid, offset_px))
    return TopAppearance(pts, lab, float(np.linalg.norm(lab, axis=1).mean()))


def appearance_of(obj, grid: OrthoGrid) -> TopAppearance | None:
    """:func:`sample_top` of a :class:`~remp_robot.perception.polygons.PerceivedObject` in its
    own view (on ``grid``; None when it carries no colour crop)."""
    if obj.top_lab is None:
        return None
    return sample_top(obj.polygon_local, obj.pose, obj.top_lab, grid, (obj.bbox_px[0], obj.bbox_px[1]))
