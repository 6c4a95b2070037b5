"""Look-alikes on a real case: two boxes of one colour a millimetre or two apart in size.

Paper case 8.1 in the ``one_color`` appearance has two rectangles of the same area and
height (8.7 x 13.2 cm and 8.9 x 13.0 cm): the association must pair each with its own goal,
not refuse the case and not swap them for shorter moves.
"""
from __future__ import annotations

import numpy as np
import pytest
import shapely

pytest.importorskip("pybullet")
pytest.importorskip("open3d")

from remp_robot.config import Config, with_overrides  # noqa: E402
from remp_robot.geometry.footprint import place_vertices  # noqa: E402
from remp_robot.geometry.scene_rules import load_scene  # noqa: E402
from remp_robot.perception import associate, make_segmenter, perceive  # noqa: E402

from tests.conftest import DATA
from tests.e2e.test_perception_sim import _render


def _owner(scene, truth: np.ndarray, obj) -> int:
    """The index of the true object whose footprint holds the perceived object's centroid."""
    c = shapely.Polygon(obj.polygon).centroid
    inside = [i for i, o in enumerate(scene.objects)
              if shapely.Polygon(place_vertices(o.polygon, truth[i])).contains(c)]
    assert len(inside) == 1
    return inside[0]


def test_one_colour_boxes_of_nearly_one_size_are_paired_with_their_own_goals():
    cfg = with_overrides(Config(), {"sim": {"appearance": "one_color"}})
    scene = load_scene(DATA / "paper40-8.1.json")
    seg = make_segmenter("depth", cfg.perception)
    (f_s, t_s), (f_g, t_g) = _render(scene, cfg, None), _render(scene, cfg, scene.goal_state)
    p_s, p_g = perceive(f_s, scene.workspace, cfg, seg), perceive(f_g, scene.workspace, cfg, seg)
    assert len(p_s.objects) == len(p_g.objects) == len(scene.objects)
    assoc = associate(p_s.objects, p_g.objects, p_g.view.grid, cfg.perception)
    # the two rectangles are reported as look-alikes, and still paired right
    assert len(assoc.lookalikes) >= 1
    for m in assoc.matches:
        assert _owner(scene, t_s, p_s.objects[m.start]) == _owner(scene, t_g, p_g.objects[m.goal])
