"""The ``sam`` segmenter: segment-anything prompted with the depth segmenter's clusters.

Optional (``pip install torch==2.14.1 torchvision==0.29.1 segment-anything``); without
those packages :func:`make_segmenter` ``("sam")`` raises :class:`MissingDependencyError`
and everything else works.  The automatic mask generator is far too slow on a CPU, so
each depth cluster prompts SAM once (its box and its centroid as a positive point) on
the top-down colour view; the mask SAM returns, restricted to the foreground, replaces
the cluster when it agrees with it (IoU >= ``sam_min_iou``), else the cluster is kept
and a warning logged (``info["kept_clusters"]``).

Weights: ``perception.sam_checkpoint`` names the file.  The official ViT-B checkpoint
(375 MB, Apache-2.0) is
https://dl.fbaipublicfiles.com/segment_anything/sam_vit_b_01ec64.pth (ViT-L:
``sam_vit_l_0b3195.pth``, ViT-H: ``sam_vit_h_4b8939.pth``, same folder).  With no
checkpoint the model has random weights: useful for tests and timing only.
"""
from __future__ import annotations

import logging

import numpy as np

from remp_robot.config import PerceptionConfig
from remp_robot.perception.errors import MissingDependencyError
from remp_robot.perception.ortho import OrthoView
from remp_robot.perception.seg_depth import depth_labels, foreground
from remp_robot.perception.segment import Segmentation, register_segmenter, relabel

log = logging.getLogger(__name__)


def _import_sam():
    try:
        import torch  # noqa: PLC0415
        from segment_anything import SamPredictor, sam_model_registry  # noqa: PLC0415
    except ImportError as e:
        from remp_robot.errors import missing_extra

        raise MissingDependencyError(missing_extra(f"the 'sam' segmenter ({e})", "torch, torchvision and "
                                                   "segment-anything", "sam")) from None
    return torch, SamPredictor, sam_model_registry


@register_segmenter("sam")
class SamSegmenter:
    """SAM refinement of the depth clusters (see the module docstring)."""

    name = "sam"

    def __init__(self, cfg: PerceptionConfig):
        torch, SamPredictor, registry = _import_sam()
        self.cfg = cfg
        self._torch = torch
        if cfg.sam_checkpoint is None:
            log.warning("sam: no perception.sam_checkpoint: random weights (tests and timing only)")
        try:
            model = registry[cfg.sam_model](checkpoint=cfg.sam_checkpoint)
        except FileNotFoundError:
            raise MissingDependencyError(f"sam checkpoint {cfg.sam_checkpoint!r} not found") from None
        model.eval()
        self.predictor = SamPredictor(model)

    def segment(self, view: OrthoView) -> Segmentation:
        base = depth_labels(view, self.cfg)
        fg = foreground(view, self.cfg)
        if base.n == 0:
            return Segmentation(base.labels, 0, "sam", {"kept_clusters": 0})
        with self._torch.inference_mode():
            self.predictor.set_image(view.color)  # RGB uint8 (H, W, 3)
            out = np.zeros_like(base.labels)
            kept = 0
            for k in range(1, base.n + 1):
                cl = base.labels == k
                rows, cols = np.nonzero(cl)
                box = np.array([cols.min(), rows.min(), cols.max(), rows.max()], dtype=float)
                pt = np.array([[cols.mean(), rows.mean()]])
                masks, scores, _ = self.predictor.predict(point_coords=pt, point_labels=np.array([1]), box=box,
                                                          multimask_output=False)
                m = masks[0].astype(bool) & fg
                union = np.count_nonzero(m | cl)
                iou = np.count_nonzero(m & cl) / union if union else 0.0
                if iou < self.cfg.sam_min_iou:
                    log.warning("sam: mask for cluster %d agrees with it only %.2f (IoU); cluster kept", k, iou)
                    m, kept = cl, kept + 1
                out[m & (out == 0)] = k
        res = view.grid.resolution_m
        labels, n = relabel(out, max(1, int(round(self.cfg.min_object_area_m2 / res**2))))
        return Segmentation(labels, n, "sam", {"kept_clusters": kept, "clusters": base.n})
