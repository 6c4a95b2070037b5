"""Segmenters: the top-down view to one label per object, behind one small interface.

A segmenter is registered by name with :func:`register_segmenter` and built with
:func:`make_segmenter`; ``perception.segmenter`` in the config names the default.  Built
in: ``depth`` (:mod:`.seg_depth`, no weights) and ``sam`` (:mod:`.seg_sam`, optional:
needs torch, torchvision and segment-anything).
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from remp_robot.config import PerceptionConfig
from remp_robot.errors import InputError
from remp_robot.perception.ortho import OrthoView


@dataclass(frozen=True, eq=False)
class Segmentation:
    """labels: ``(rows, cols)`` int32 over the view's grid, 0 = no object, 1..n objects.

    ``info`` holds segmenter-specific notes (counts, warnings) for logs and reports.
    """

    labels: np.ndarray
    n: int
    segmenter: str
    info: dict = field(default_factory=dict)


class Segmenter(Protocol):
    """What every segmenter offers."""

    name: str

    def segment(self, view: OrthoView) -> Segmentation:
        """Label the objects of ``view``."""
        ...


SegmenterFactory = Callable[[PerceptionConfig], Segmenter]
_REGISTRY: dict[str, SegmenterFactory] = {}
# Built-ins are registered when their module is imported (lazily: SAM needs torch).
_BUILTIN_MODULES = {"depth": "remp_robot.perception.seg_depth", "sam": "remp_robot.perception.seg_sam"}


def register_segmenter(name: str) -> Callable[[SegmenterFactory], SegmenterFactory]:
    """Decorator: register ``factory(cfg) -> Segmenter`` under ``name``."""

    def deco(factory: SegmenterFactory) -> SegmenterFactory:
        _REGISTRY[name] = factory
        return factory

    return deco


def segmenter_names() -> list[str]:
    return sorted(set(_REGISTRY) | set(_BUILTIN_MODULES))


def make_segmenter(name: str, cfg: PerceptionConfig) -> Segmenter:
    """Build the segmenter registered as ``name`` (an unknown name is an :class:`InputError`)."""
    if name not in _REGISTRY and name in _BUILTIN_MODULES:
        importlib.import_module(_BUILTIN_MODULES[name])
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise InputError(f"unknown segmenter {name!r} (known: {', '.join(segmenter_names())})") from None
    return factory(cfg)


def relabel(labels: np.ndarray, min_area_px: int) -> tuple[np.ndarray, int]:
    """Drop labels smaller than ``min_area_px`` and renumber the rest 1..n in order."""
    counts = np.bincount(labels.ravel())
    keep = np.flatnonzero(counts >= min_area_px)
    keep = keep[keep != 0]
    lut = np.zeros(len(counts), dtype=np.int32)
    lut[keep] = np.arange(1, len(keep) + 1, dtype=np.int32)
    return lut[labels], int(len(keep))
