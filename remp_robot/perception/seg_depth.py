"""The ``depth`` segmenter: height above the table, split along colour and height edges.

1. foreground: cells higher than ``min_object_height_m`` (small holes closed);
2. edges: neighbouring foreground cells whose CIE Lab colours differ by more than
   ``color_edge_threshold`` or whose heights differ by more than
   ``height_edge_threshold_m`` -- so touching objects of equal height still split
   where their colours differ;
3. seeds: 4-connected components of foreground minus edges, at least
   ``min_object_area_m2``;
4. the edge cells are given back to the neighbouring seed (constrained growth), so masks
   keep their full extent.
"""
from __future__ import annotations

import logging

import cv2
import numpy as np

from remp_robot.config import PerceptionConfig
from remp_robot.perception.ortho import OrthoView
from remp_robot.perception.segment import Segmentation, register_segmenter, relabel

log = logging.getLogger(__name__)


def lab_image(rgb: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB to float32 CIE Lab (L in 0..100)."""
    return cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)


def foreground(view: OrthoView, cfg: PerceptionConfig) -> np.ndarray:
    """``(rows, cols)`` bool: object cells (highest point above ``min_object_height_m``)."""
    h = np.nan_to_num(view.height, nan=0.0)
    fg = (h > cfg.min_object_height_m).astype(np.uint8)
    # close one-cell gaps (cells without a point inside a top face)
    closed = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    fg = fg | (closed & (~view.valid).astype(np.uint8))
    return fg.astype(bool)


def edge_cells(view: OrthoView, fg: np.ndarray, cfg: PerceptionConfig) -> np.ndarray:
    """Foreground cells on a colour or height edge between 4-neighbours."""
    lab = lab_image(view.color)
    h = np.nan_to_num(view.height, nan=0.0)
    edge = np.zeros_like(fg)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis], b[axis] = slice(1, None), slice(None, -1)
        a, b = tuple(a), tuple(b)
        both = fg[a] & fg[b]
        d_col = np.linalg.norm(lab[a] - lab[b], axis=-1)
        d_h = np.abs(h[a] - h[b])
        cut = both & ((d_col > cfg.color_edge_threshold) | (d_h > cfg.height_edge_threshold_m))
        edge[a] |= cut
        edge[b] |= cut
    return edge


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


def depth_labels(view: OrthoView, cfg: PerceptionConfig) -> Segmentation:
    """Segment ``view`` (see the module docstring)."""
    res = view.grid.resolution_m
    min_px = max(1, int(round(cfg.min_object_area_m2 / res**2)))
    fg = foreground(view, cfg)
    edge = edge_cells(view, fg, cfg)
    seeds = (fg & ~edge).astype(np.uint8)
    _, lab = cv2.connectedComponents(seeds, connectivity=4)
    lab, n_seeds = relabel(lab.astype(np.int32), max(1, min_px // 4))
    lab = grow(lab, fg)
    lab, n = relabel(lab, min_px)
    log.debug("depth segmenter: %d fg cells, %d edge cells, %d seeds, %d objects",
              int(fg.sum()), int(edge.sum()), n_seeds, n)
    return Segmentation(lab, n, "depth", {"foreground_cells": int(fg.sum()), "edge_cells": int(edge.sum())})


class DepthSegmenter:
    """Height + colour edges; needs no weights."""

    name = "depth"

    def __init__(self, cfg: PerceptionConfig):
        self.cfg = cfg

    def segment(self, view: OrthoView) -> Segmentation:
        return depth_labels(view, self.cfg)


@register_segmenter("depth")
def _make(cfg: PerceptionConfig) -> DepthSegmenter:
    return DepthSegmenter(cfg)
