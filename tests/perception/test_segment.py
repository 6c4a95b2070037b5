"""The segmenter interface: registry, relabelling, the perception config section."""
from __future__ import annotations

import numpy as np
import pytest

from remp_robot.config import Config, PerceptionConfig, load_config
from remp_robot.errors import InputError
from remp_robot.perception import make_segmenter, register_segmenter, segmenter_names
from remp_robot.perception.segment import Segmentation, relabel

from tests.perception.synth import view_of


def test_segmenter_registry():
    assert {"depth", "sam"} <= set(segmenter_names())
    with pytest.raises(InputError, match="unknown segmenter"):
        make_segmenter("nope", PerceptionConfig())

    class Nothing:
        name = "nothing"

        def segment(self, view):
            return Segmentation(np.zeros(view.grid.shape, np.int32), 0, "nothing")

    register_segmenter("nothing")(lambda cfg: Nothing())
    assert make_segmenter("nothing", PerceptionConfig()).segment(view_of([])).n == 0


def test_relabel_drops_small_and_renumbers():
    lab = np.array([[0, 3, 3, 3], [5, 5, 0, 7], [5, 5, 0, 0]], np.int32)
    out, n = relabel(lab, 3)
    assert n == 2 and out.max() == 2
    assert (out[lab == 3] == 1).all() and (out[lab == 5] == 2).all() and (out[lab == 7] == 0).all()


def test_perception_config_section():
    cfg = Config()
    assert cfg.perception.segmenter == "depth" and cfg.perception.sam_model == "vit_b"
    assert load_config(None, ["perception.resolution_m=0.003"]).perception.resolution_m == 0.003
    with pytest.raises(InputError):
        load_config(None, ["perception.resolution_m=-1"])
