"""``perceive(frame, workspace, cfg)``: one RGB-D frame to the objects on the table.

Stages (each timed): ``cloud`` (back-projection), ``table`` (plane fit and correction),
``ortho`` (top-down view), ``segment`` (the configured segmenter), ``polygons``
(outlines, poses, heights, colours).  Uses the frame alone (and the workspace size).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

from remp_robot.config import Config, PerceptionConfig
from remp_robot.model.frame import Frame
from remp_robot.model.scene import Workspace
from remp_robot.perception.cloud import frame_cloud
from remp_robot.perception.ortho import OrthoGrid, OrthoView, make_ortho
from remp_robot.perception.polygons import PerceivedObject, objects_from_labels
from remp_robot.perception.segment import Segmentation, Segmenter, make_segmenter
from remp_robot.perception.table import TablePlane, fit_table

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PerceivedScene:
    """objects: in segmenter label order (arbitrary: match views with
    :func:`~remp_robot.perception.association.associate`).  timings_s: seconds per stage."""

    objects: tuple[PerceivedObject, ...]
    view: OrthoView
    segmentation: Segmentation
    table: TablePlane
    timings_s: dict[str, float]

    def to_json(self) -> dict:
        """The ``perceive --json`` object: ``objects`` (+ ``segmenter``, ``timings_s``)."""
        return {"objects": [o.to_json() for o in self.objects], "segmenter": self.segmentation.segmenter,
                "timings_s": {k: round(v, 4) for k, v in self.timings_s.items()}}


def perceive(frame: Frame, workspace: Workspace | tuple[float, float], cfg: Config | PerceptionConfig,
             segmenter: Segmenter | None = None) -> PerceivedScene:
    """The objects in ``frame`` over a ``workspace`` (or ``(width, depth)`` metres).

    ``segmenter``: a ready instance (reuse one across frames: SAM loads its model once);
    default: ``make_segmenter(cfg.segmenter)``.  Raises :class:`BadFrameError` (an
    InputError) for a frame without pose, depth or table.
    """
    pc = cfg.perception if isinstance(cfg, Config) else cfg
    w, d = (workspace.width, workspace.depth) if isinstance(workspace, Workspace) else workspace
    if segmenter is None:
        segmenter = make_segmenter(pc.segmenter, pc)
    times: dict[str, float] = {}
    t = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal t
        now = time.perf_counter()
        times[name] = now - t
        t = now

    cloud = frame_cloud(frame)
    lap("cloud")
    table = fit_table(cloud.points, pc)
    cloud = cloud.transformed(table.correction)
    lap("table")
    view = make_ortho(cloud.points, cloud.colors, OrthoGrid.over(w, d, pc.resolution_m))
    lap("ortho")
    seg = segmenter.segment(view)
    lap("segment")
    objs = objects_from_labels(view, seg.labels, seg.n, pc.polygon_tolerance_m)
    lap("polygons")
    times["total"] = float(sum(times.values()))
    log.info("perceived %d objects in %.3f s (%s)", len(objs), times["total"],
             ", ".join(f"{k} {v:.3f}" for k, v in times.items() if k != "total"))
    return PerceivedScene(tuple(objs), view, seg, table, times)
