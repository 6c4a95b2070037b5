"""The ``depth`` segmenter: planar top patches, bounded by height and by colour against the table.

An object's top is one plane at one height whatever is printed on it, so the view is cut
into planar patches, never along the print:

1. table model: the CIE Lab colour (median and spread) of the cells at table height;
2. foreground: cells whose mean height is above ``min_object_height_m`` (a 3x3 median
   first, so single noisy cells do not count), plus the low cells next to them whose
   colour is not the table's (:func:`foreground`) -- the boundary of a thin object comes
   from colour where its height is too small to trust;
3. patches: 4-connected foreground cells left after cutting height steps larger than
   ``height_edge_threshold_m`` and steep cells (the local normal tilted more than
   ``max_top_slope_rad``: side walls, depth edges) -- tops at one height and one normal;
4. the cut cells go back to the neighbouring patch (constrained growth), so masks keep
   their full extent; patches under ``min_object_area_m2`` are dropped;
5. a patch is split along colour edges only where the split looks like two objects, not
   print (:func:`colour_split`): every part large, each part's colour uniform, and the
   parts' union clearly less convex than each part (two boxes side by side at a notch).
   Touching objects of one height that form a convex outline, or printed ones, stay one
   patch here; the loop tells them apart with their known outlines
   (:mod:`~remp_robot.perception.tracking`).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from remp_robot.config import PerceptionConfig
from remp_robot.perception.ortho import OrthoView
from remp_robot.perception.segment import Segmentation, register_segmenter, relabel

log = logging.getLogger(__name__)

def lab_image(rgb: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB to float32 CIE Lab (L in 0..100)."""
    return cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)


@dataclass(frozen=True)
class TableColour:
    """The table's colour: median Lab and a robust spread (1.4826 x median distance)."""

    lab: np.ndarray
    spread: float

    def distance(self, lab: np.ndarray) -> np.ndarray:
        return np.linalg.norm(lab - self.lab, axis=-1)


def table_colour(view: OrthoView, lab: np.ndarray) -> TableColour:
    tab = view.table_cells()
    if tab.sum() < 50:
        return TableColour(np.array([50.0, 0.0, 0.0]), 1e9)  # no table in view: colour never decides
    px = lab[tab]
    med = np.median(px, axis=0)
    spread = 1.4826 * float(np.median(np.linalg.norm(px - med, axis=1)))
    return TableColour(med, max(spread, 0.5))


def smooth_height(view: OrthoView) -> np.ndarray:
    """The mean-height map, 3x3 median filtered (NaN = 0: no point reads as table)."""
    h = np.nan_to_num(view.mean_height, nan=0.0).astype(np.float32)
    return cv2.medianBlur(h, 3)


def foreground(view: OrthoView, cfg: PerceptionConfig, lab: np.ndarray | None = None,
               table: TableColour | None = None) -> np.ndarray:
    """``(rows, cols)`` bool: object cells (see the module docstring, step 2)."""
    lab = lab_image(view.color) if lab is None else lab
    table = table_colour(view, lab) if table is None else table
    h = smooth_height(view)
    fg = (h > cfg.min_object_height_m).astype(np.uint8)
    # close one-cell gaps (cells without a point inside a top face)
    closed = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    fg = fg | (closed & (~view.valid).astype(np.uint8))
    # the rim of a thin object: low cells next to it, raised a little and not table-coloured
    near = cv2.dilate(fg, np.ones((5, 5), np.uint8)).astype(bool) & ~fg.astype(bool)
    raised = np.nan_to_num(view.height, nan=0.0) > cfg.rim_min_height_m
    not_table = table.distance(lab) > max(cfg.table_colour_sigmas * table.spread, cfg.table_colour_min_delta)
    rim = near & raised & not_table & view.valid
    return fg.astype(bool) | rim


def cut_cells(view: OrthoView, fg: np.ndarray, cfg: PerceptionConfig) -> np.ndarray:
    """Foreground cells on a height step between 4-neighbours or on a steep slope."""
    h = smooth_height(view)
    cut = neighbour_steps(h, fg, cfg.height_edge_threshold_m)
    res = view.grid.resolution_m
    gx = cv2.Sobel(h, cv2.CV_32F, 1, 0, ksize=3) / (8.0 * res)
    gy = cv2.Sobel(h, cv2.CV_32F, 0, 1, ksize=3) / (8.0 * res)
    steep = np.hypot(gx, gy) > np.tan(cfg.max_top_slope_rad)
    return (cut | steep) & fg


def grow(labels: np.ndarray, allowed: np.ndarray, max_iter: int = 20) -> np.ndarray:
    """Grow labels into unlabelled ``allowed`` cells, one 3x3 step at a time."""
    labels = labels.copy()
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(max_iter):
        todo = allowed & (labels == 0)
        if not todo.any():
            break
        grown = cv2.dilate(labels.astype(np.float32), kernel).astype(np.int32)
        take = todo & (grown > 0)
        if not take.any():
            break
        labels[take] = grown[take]
    return labels


def neighbour_steps(values: np.ndarray, mask: np.ndarray, threshold: float) -> np.ndarray:
    """Cells of ``mask`` on a step larger than ``threshold`` to a 4-neighbour in it: the
    difference of ``(H, W)`` values (heights), or the distance of ``(H, W, C)`` ones (CIE Lab)."""
    edge = np.zeros_like(mask)
    after, before, every = slice(1, None), slice(None, -1), slice(None)
    for a, b in (((after,), (before,)), ((every, after), (every, before))):  # rows, then columns
        d = values[a] - values[b]
        step = mask[a] & mask[b] & ((np.abs(d) if d.ndim == 2 else np.linalg.norm(d, axis=-1)) > threshold)
        edge[a] |= step
        edge[b] |= step
    return edge


def _solidity(mask: np.ndarray) -> float:
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not cs:
        return 0.0
    pts = np.concatenate(cs)
    hull = cv2.contourArea(cv2.convexHull(pts))
    return float(mask.sum()) / max(hull, 1.0) if hull > 0 else 0.0


def _uniform(lab_px: np.ndarray, cfg: PerceptionConfig) -> bool:
    med = np.median(lab_px, axis=0)
    return float(np.mean(np.linalg.norm(lab_px - med, axis=1) < cfg.color_edge_threshold / 2)) >= cfg.uniform_fraction


def colour_split(patch: np.ndarray, lab: np.ndarray, cfg: PerceptionConfig, min_px: int) -> list[np.ndarray]:
    """``patch`` (bool, a crop) as one mask, or as the masks of the objects it holds when
    its colour edges separate it into parts that look like objects (module docstring, 5)."""
    edge = neighbour_steps(lab, patch, cfg.color_edge_threshold)
    if not edge.any():
        return [patch]
    n, cc = cv2.connectedComponents((patch & ~edge).astype(np.uint8), connectivity=4)
    sizes = np.bincount(cc.ravel(), minlength=n)
    big = [k for k in range(1, n) if sizes[k] >= min_px]
    if len(big) < 2:
        return [patch]
    seeds = np.zeros(cc.shape, np.int32)
    for i, k in enumerate(big, 1):
        seeds[cc == k] = i
    parts_lab = grow(seeds, patch, max_iter=50)
    parts = [parts_lab == i for i in range(1, len(big) + 1)]
    whole = _solidity(patch)
    for m in parts:
        if not _uniform(lab[m & ~edge], cfg) or _solidity(m) < whole + cfg.split_solidity_gain:
            return [patch]
    return parts


def depth_labels(view: OrthoView, cfg: PerceptionConfig) -> Segmentation:
    """Segment ``view`` (see the module docstring)."""
    res = view.grid.resolution_m
    min_px = max(1, int(round(cfg.min_object_area_m2 / res**2)))
    lab = lab_image(view.color)
    table = table_colour(view, lab)
    fg = foreground(view, cfg, lab, table)
    cut = cut_cells(view, fg, cfg)
    _, cc = cv2.connectedComponents((fg & ~cut).astype(np.uint8), connectivity=4)
    cc, n_patches = relabel(cc.astype(np.int32), max(1, min_px // 4))
    cc = grow(cc, fg)
    cc, n_patches = relabel(cc, min_px)
    out = np.zeros_like(cc)
    n = splits = 0
    for k in range(1, n_patches + 1):
        rows, cols = np.nonzero(cc == k)
        r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        crop = cc[r0:r1, c0:c1] == k
        parts = colour_split(crop, lab[r0:r1, c0:c1], cfg, min_px)
        splits += len(parts) - 1
        for m in parts:
            n += 1
            out[r0:r1, c0:c1][m] = n
    log.debug("depth segmenter: %d fg cells, %d cut cells, %d patches, %d colour splits, table Lab %s +- %.1f",
              int(fg.sum()), int(cut.sum()), n_patches, splits, np.round(table.lab, 1), table.spread)
    return Segmentation(out, n, "depth", {"foreground_cells": int(fg.sum()), "cut_cells": int(cut.sum()),
                                          "patches": n_patches, "colour_splits": splits,
                                          "table_lab": [round(float(v), 1) for v in table.lab],
                                          "table_spread": round(table.spread, 2)})


@register_segmenter("depth")
class DepthSegmenter:
    """Planar patches + colour against the table; needs no weights."""

    name = "depth"

    def __init__(self, cfg: PerceptionConfig):
        self.cfg = cfg

    def segment(self, view: OrthoView) -> Segmentation:
        return depth_labels(view, self.cfg)
