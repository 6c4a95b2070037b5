"""The sim's appearance conditions: thin bodies, one colour, printed covers, lighting."""
from __future__ import annotations

import numpy as np
import pytest

from remp_robot.backends.sim.appearance import (APPEARANCES, LIGHTING, ONE_COLOR, THIN_MIN_M, apply_appearance,
                                                cover_texture, is_printed, object_seed)
from remp_robot.config import Config, SimConfig, with_overrides

from tests.conftest import make_scene, obj, rect


def _scene():
    return make_scene(obj("a", rect(0.10, 0.06), [0.2, 0.2, 0], [0.5, 0.3, 0], height=0.05),
                      obj("b", rect(0.05, 0.05), [0.5, 0.2, 0], [0.2, 0.3, 0], height=0.02))


def test_thin_and_one_colour_scenes():
    s = _scene()
    thin = apply_appearance(s, "thin")
    assert [o.height for o in thin.objects] == pytest.approx([0.015, THIN_MIN_M])
    assert [o.height for o in s.objects] == [0.05, 0.02]  # the case itself is unchanged
    one = apply_appearance(s, "one_color")
    assert {o.color for o in one.objects} == {ONE_COLOR}
    assert apply_appearance(s, "printed") is s and is_printed("thin_printed") and not is_printed("thin")
    with pytest.raises(ValueError, match="unknown sim appearance"):
        apply_appearance(s, "glossy")
    assert set(APPEARANCES) == set(SimConfig.model_fields["appearance"].annotation.__args__)
    assert set(LIGHTING) == set(SimConfig.model_fields["lighting"].annotation.__args__)


def test_cover_is_deterministic_textured_and_not_symmetric():
    a = cover_texture((0.12, 0.08), "#e6194b", object_seed("o1", 1))
    b = cover_texture((0.12, 0.08), "#e6194b", object_seed("o1", 1))
    c = cover_texture((0.12, 0.08), "#e6194b", object_seed("o2", 2))
    assert a.shape == (80, 120, 3) and np.array_equal(a, b) and not np.array_equal(a, c)
    assert len(np.unique(a.reshape(-1, 3), axis=0)) >= 3  # base, blocks, print
    turned = a[::-1, ::-1]
    assert np.mean(np.any(a != turned, axis=-1)) > 0.1  # the print tells the turn


@pytest.mark.parametrize("appearance", ["printed", "thin_printed"])
def test_printed_bodies_render_their_covers(appearance):
    pytest.importorskip("pybullet")
    from remp_robot.backends.sim.cell import SimCell
    from remp_robot.execution.survey import go_to_survey, grab_frame

    scene = _scene()
    colours = {}
    for app in ("plain", appearance):
        cfg = with_overrides(Config(), {"sim": {"appearance": app, "lighting": "side"}})
        with SimCell(scene, cfg) as cell:
            if app != "plain":
                assert [cell.world.scene.objects[i].height for i in range(2)][0] == pytest.approx(
                    0.05 if appearance == "printed" else 0.015)
            go_to_survey(cell.robot, cfg, scene.workspace)
            colours[app] = grab_frame(cell.camera, cell.robot, cfg).color
    # same geometry and light: only the tops differ, and the printed ones carry more colours
    changed = np.any(colours["plain"] != colours[appearance], axis=-1)
    assert 0.002 < changed.mean() < 0.2
    def kinds(px):  # distinct colours, coarsely (shading varies a plain top a little)
        return len(np.unique(px.astype(int) // 48, axis=0))

    assert kinds(colours[appearance][changed]) > kinds(colours["plain"][changed]) + 2
