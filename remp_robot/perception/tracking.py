"""Later looks: the known objects searched for where they are expected, by their outlines.

After the first look every object's outline, height and top are known.  A later view is
not segmented from nothing: each known footprint is registered near the pose it is
expected at (:func:`track`) onto the cells seen at its height -- the segmenter's
foreground (:func:`~remp_robot.perception.seg_depth.foreground`, colour against the table
included) within ``track_search_m`` of where it should be, cut to the parts that touch
that place -- with the expected pose as the prior and as a start of the search, outline
distances capped (a touching neighbour hides part of the outline), and the top's
appearance settling the turns of a nearly symmetric outline.  It counts as found when
``track_min_cover`` of the placed footprint is seen at its height.

A known object not found there (it slipped, fell, was moved by hand) is searched for
among the segments of the whole view that no found object explains.  Foreground left
over at the end (no known footprint over it) is an extra object.  :class:`Track` says
which objects are missing and where the extras are; :func:`observe_known` turns that into
one clear error (missing) or a warning (extra).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
import shapely

from remp_robot.config import PerceptionConfig
from remp_robot.geometry.footprint import place_vertices, valid_polygon
from remp_robot.perception.appearance import appearance_of
from remp_robot.perception.errors import MissingObjectError
from remp_robot.perception.ortho import OrthoView
from remp_robot.perception.polygons import (PerceivedObject, area_centroid, balanced_lab, objects_from_labels,
                                            table_gain)
from remp_robot.perception.registration import Registration, frame_pose, register_mask
from remp_robot.perception.seg_depth import depth_labels, foreground

log = logging.getLogger(__name__)

TRUNCATE_PX = 3.0
MAX_ERROR_M = 0.003


@dataclass(frozen=True)
class Found:
    """A known object in the new view: its registration, the share of its placed
    footprint seen at its height, and how it was found (``tracked`` near the expected
    pose, or ``searched`` among the segments of the whole view)."""

    registration: Registration
    cover: float
    how: str


@dataclass(frozen=True)
class Extra:
    """Foreground that no known object explains: centre ``(x, y)`` (m), area, height."""

    xy: tuple[float, float]
    area_m2: float
    height_m: float

    def describe(self) -> str:
        return (f"an object of {self.area_m2 * 1e4:.0f} cm2, {self.height_m * 1000:.0f} mm tall, "
                f"at x={self.xy[0]:.3f} y={self.xy[1]:.3f}")


@dataclass(frozen=True)
class Track:
    """found: per known object, a :class:`Found` or None (missing)."""

    found: tuple[Found | None, ...]
    extras: tuple[Extra, ...]

    @property
    def missing(self) -> tuple[int, ...]:
        return tuple(i for i, f in enumerate(self.found) if f is None)

    def poses(self) -> np.ndarray:
        """``(n, 3)`` poses of the known objects (every one must be found)."""
        if self.missing:
            raise ValueError(f"known objects {list(self.missing)} not found")
        return np.array([f.registration.pose for f in self.found], dtype=float)


def footprint_cells(view: OrthoView, poly_local: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``(rows, cols)`` bool: the grid cells whose centres the placed footprint covers."""
    g = view.grid
    poly = place_vertices(poly_local, pose)
    out = np.zeros(g.shape, bool)
    uv = g.to_image(poly)
    c0, r0 = np.maximum(np.floor(uv.min(axis=0)).astype(int), 0)
    c1, r1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + 1, [g.cols, g.rows])
    if c1 <= c0 or r1 <= r0:
        return out
    cu, rv = np.meshgrid(np.arange(c0, c1), np.arange(r0, r1))
    xy = g.to_workspace(np.stack([cu.ravel(), rv.ravel()], axis=1))
    out[r0:r1, c0:c1] = shapely.contains_xy(valid_polygon(poly), xy[:, 0], xy[:, 1]).reshape(cu.shape)
    return out


def _at_height(view: OrthoView, fg: np.ndarray, height_m: float) -> np.ndarray:
    """Foreground cells that can be part of a top at ``height_m``."""
    top = np.nan_to_num(view.height, nan=0.0)
    band = max(0.4 * height_m, 0.005)
    return fg & (top > 0.5 * height_m) & (np.nan_to_num(view.mean_height, nan=0.0) < height_m + band)


def _window(view: OrthoView, poly_local: np.ndarray, pose: np.ndarray, margin_m: float) -> tuple[slice, slice]:
    uv = view.grid.to_image(place_vertices(poly_local, pose))
    m = margin_m / view.grid.resolution_m
    c0, r0 = np.floor(uv.min(axis=0) - m).astype(int)
    c1, r1 = np.ceil(uv.max(axis=0) + m).astype(int) + 1
    rows, cols = view.grid.shape
    return slice(max(0, r0), min(rows, r1)), slice(max(0, c0), min(cols, c1))


def track_one(obj: PerceivedObject, view: OrthoView, lab: np.ndarray, fg: np.ndarray, expected: np.ndarray,
              cfg: PerceptionConfig) -> Found | None:
    """Register one known object near ``expected`` (see the module docstring)."""
    target = _at_height(view, fg, obj.height_m)
    rs, cs = _window(view, obj.polygon_local, expected, cfg.track_search_m)
    crop = target[rs, cs]
    if crop.sum() < 10:
        return None
    # keep the parts of the window's foreground that touch where the object should be
    want = footprint_cells(view, obj.polygon_local, expected)[rs, cs]
    n, cc = cv2.connectedComponents(crop.astype(np.uint8), connectivity=4)
    keep = np.unique(cc[want & crop])
    keep = keep[keep > 0]
    if len(keep) == 0:
        return None
    mask = np.isin(cc, keep)
    app = appearance_of(obj, view.grid)  # views share one resolution
    reg = register_mask(obj.outline_local, mask, view.grid, (cs.start, rs.start), prior=expected,
                        step_rad=cfg.registration_step_rad, appearance=app, target_lab=lab[rs, cs],
                        flip_tie_px=cfg.flip_tie_px, starts=(np.asarray(expected, float),), truncate_px=TRUNCATE_PX)
    placed = footprint_cells(view, obj.polygon_local, reg.pose)
    cover = float((placed & target).sum()) / max(int(placed.sum()), 1)
    if cover < cfg.track_min_cover or reg.error_m > MAX_ERROR_M:
        log.debug("track: object at %s not found near its expected pose (cover %.2f, error %.1f mm)",
                  np.round(expected, 3), cover, reg.error_m * 1000)
        return None
    return Found(reg, cover, "tracked")


def track(known: Sequence[PerceivedObject], view: OrthoView, expected: np.ndarray, cfg: PerceptionConfig) -> Track:
    """Find every ``known`` object (first-look :class:`PerceivedObject` s) in ``view``,
    each expected at ``expected[i]`` (its pose in its own first-seen frame)."""
    expected = np.asarray(expected, dtype=float)
    gain = table_gain(view)
    lab = balanced_lab(view.color, gain)
    fg = foreground(view, cfg)
    found: list[Found | None] = [track_one(o, view, lab, fg, expected[i], cfg) for i, o in enumerate(known)]
    covered = _covered(view, known, found)
    if any(f is None for f in found):
        found = _search(known, found, view, lab, fg, covered, cfg)
        covered = _covered(view, known, found)
    extras = _extras(view, fg, covered, cfg)
    if extras:
        log.debug("track: %d extra regions", len(extras))
    return Track(tuple(found), tuple(extras))


def _covered(view: OrthoView, known: Sequence[PerceivedObject], found: Sequence[Found | None]) -> np.ndarray:
    """The cells of the found objects' placed footprints."""
    covered = np.zeros(view.grid.shape, bool)
    for o, f in zip(known, found):
        if f is not None:
            covered |= footprint_cells(view, o.polygon_local, f.registration.pose)
    return covered


def _search(known: Sequence[PerceivedObject], found: list[Found | None], view: OrthoView, lab: np.ndarray,
            fg: np.ndarray, covered: np.ndarray, cfg: PerceptionConfig) -> list[Found | None]:
    """Missing known objects among the parts of the whole view that no found object
    explains: each segment less the cells of the found footprints, split into its
    connected parts (a missing object pushed against a found one is one segment with it),
    registered on the foreground that no found object covers."""
    seg = depth_labels(view, cfg)
    labels, n = unexplained_parts(seg.labels, seg.n, covered, cfg.min_object_area_m2 / view.grid.resolution_m**2)
    parts = objects_from_labels(view, labels, n, cfg.polygon_tolerance_m)
    free_fg = fg & ~covered
    out = list(found)
    for i, f in enumerate(found):
        if f is not None:
            continue
        o = known[i]
        best: Found | None = None
        for s in parts:
            if abs(s.height_m - o.height_m) > max(0.4 * o.height_m, 0.005):
                continue
            if abs(s.area_m2 - o.area_m2) > 0.3 * o.area_m2:
                continue
            # from the pose of the known frame that puts the known outline's centroid on the segment's
            guess = frame_pose(area_centroid(s.polygon), float(s.pose[2]), area_centroid(o.polygon_local))
            f2 = track_one(o, view, lab, free_fg, guess, cfg)
            if f2 is not None and (best is None or f2.registration.error_m < best.registration.error_m):
                best = Found(f2.registration, f2.cover, "searched")
        if best is not None:
            out[i] = best
            log.info("track: known object %d found away from where it was expected, at %s", i,
                     np.round(best.registration.pose, 3))
    return out


def unexplained_parts(labels: np.ndarray, n: int, covered: np.ndarray, min_px: float) -> tuple[np.ndarray, int]:
    """``(labels, n)``: the connected parts of each segment ``1..n`` outside ``covered``
    (a 3x3 opening first, so the one-cell rims a footprint leaves along its outline do not
    join parts), those of at least ``min_px`` cells, numbered from 1."""
    out = np.zeros_like(labels)
    m = 0
    kernel = np.ones((3, 3), np.uint8)
    for k in range(1, n + 1):
        part = cv2.morphologyEx(((labels == k) & ~covered).astype(np.uint8), cv2.MORPH_OPEN, kernel)
        if not part.any():
            continue
        nc, cc, stats, _ = cv2.connectedComponentsWithStats(part, connectivity=4)
        for c in range(1, nc):
            if stats[c, cv2.CC_STAT_AREA] >= min_px:
                m += 1
                out[cc == c] = m
    return out, m


def _extras(view: OrthoView, fg: np.ndarray, covered: np.ndarray, cfg: PerceptionConfig) -> list[Extra]:
    res = view.grid.resolution_m
    near = cv2.dilate(covered.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    left = (fg & ~near).astype(np.uint8)
    left = cv2.morphologyEx(left, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, cc, stats, cents = cv2.connectedComponentsWithStats(left, connectivity=4)
    min_px = cfg.min_object_area_m2 / res**2
    out = []
    h = np.nan_to_num(view.mean_height, nan=0.0)
    for k in range(1, n):
        if stats[k, cv2.CC_STAT_AREA] < min_px:
            continue
        xy = view.grid.to_workspace(cents[k])
        out.append(Extra((float(xy[0]), float(xy[1])), float(stats[k, cv2.CC_STAT_AREA]) * res**2,
                         float(np.median(h[cc == k]))))
    return out


def describe_known(o: PerceivedObject, i: int, name: str | None = None) -> str:
    return (f"{name or f'object {i}'} ({o.color}, {o.area_m2 * 1e4:.0f} cm2, {o.height_m * 1000:.0f} mm tall)")


def observe_known(known: Sequence[PerceivedObject], view: OrthoView, expected: np.ndarray, cfg: PerceptionConfig,
                  names: Sequence[str] | None = None) -> Track:
    """:func:`track`, with a missing object a :class:`MissingObjectError` naming every
    missing one and where it was expected, and extra objects a warning naming each."""
    tr = track(known, view, expected, cfg)
    label = list(names) if names is not None else [f"object {i}" for i in range(len(known))]
    if tr.missing:
        raise MissingObjectError(
            f"{len(tr.missing)} of the {len(known)} known objects not seen: " + "; ".join(
                f"{describe_known(known[i], i, label[i])} expected at x={expected[i][0]:.3f} y={expected[i][1]:.3f}"
                for i in tr.missing)
            + (f"; not known: {'; '.join(e.describe() for e in tr.extras)}" if tr.extras else ""))
    if tr.extras:
        log.warning("%d object(s) on the table that the goal does not have: %s", len(tr.extras),
                    "; ".join(e.describe() for e in tr.extras))
    return tr
