"""The ``sam`` segmenter with a random-weight ViT-B (skipped without torch / segment-anything)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("torchvision")
pytest.importorskip("segment_anything")

from remp_robot.config import PerceptionConfig  # noqa: E402
from remp_robot.perception import MissingDependencyError, make_segmenter  # noqa: E402
from remp_robot.perception.ortho import OrthoGrid, make_ortho  # noqa: E402
from remp_robot.perception.seg_depth import depth_labels  # noqa: E402


def _view():
    g = OrthoGrid.over(0.12, 0.08, 0.002)
    xs, ys = np.meshgrid(np.arange(0, 0.12, 0.001) + 0.0005, np.arange(0, 0.08, 0.001) + 0.0005)
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    rgb = np.full((len(pts), 3), 140, np.uint8)
    for x0, col in ((0.02, (200, 30, 40)), (0.07, (40, 60, 220))):
        box = (pts[:, 0] > x0) & (pts[:, 0] < x0 + 0.03) & (pts[:, 1] > 0.02) & (pts[:, 1] < 0.06)
        pts[box, 2] = 0.05
        rgb[box] = col
    return make_ortho(pts, rgb, g)


@pytest.mark.slow  # one SAM image encoding: ~10-20 s on 2 CPU cores
def test_sam_random_weights_segments_the_depth_clusters():
    cfg = PerceptionConfig(segmenter="sam", sam_checkpoint=None)
    seg = make_segmenter("sam", cfg)
    view = _view()
    out = seg.segment(view)
    base = depth_labels(view, cfg)
    assert out.segmenter == "sam" and out.labels.shape == view.grid.shape
    assert out.info["clusters"] == base.n == 2
    # random weights: each label is SAM's mask or (when it disagrees) the depth cluster,
    # never outside the foreground
    assert out.n == 2
    assert not np.any((out.labels > 0) & (base.labels == 0) & (np.nan_to_num(view.height) < cfg.min_object_height_m))


def test_sam_missing_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(MissingDependencyError, match="not found"):
        make_segmenter("sam", PerceptionConfig(segmenter="sam", sam_checkpoint=str(tmp_path / "none.pth")))
