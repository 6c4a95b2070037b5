"""Issue 14's closed-loop failure on paper case 8.1 with thin printed objects, in the sim:
the yellow decagon (the case's o2, 15 mm thin here) barely takes the cups' 60 mm span
(about 2.3 mm to spare on its true outline).  Its simplified perceived polygon (chords
of the Douglas-Peucker outline, inside the face) left less than the 2 mm clearance the
grasp needs, so every pick of it was refused without a command (``no_grip``) and the
loop planned the same pick again until its actions were used up.  The grasp is now fitted
to the measured outline; here the first look, the case and the executor are made as
the loop makes them (:class:`CameraObserver`, ``top_outlines``) and the pick is run."""
from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("open3d")
pytest.importorskip("pybullet")

from remp_robot.backends.cell import make_cell  # noqa: E402
from remp_robot.config import load_config  # noqa: E402
from remp_robot.execution.executor import ActionExecutor  # noqa: E402
from remp_robot.geometry.grasp import grasp_candidates  # noqa: E402
from remp_robot.geometry.pose_error import goal_errors  # noqa: E402
from remp_robot.geometry.scene_rules import load_scene  # noqa: E402
from remp_robot.loop.observe import CameraObserver, cell_look, sim_goal_view  # noqa: E402
from remp_robot.model.plan import Action  # noqa: E402
from remp_robot.model.scene import Primitive  # noqa: E402

from tests.conftest import DATA


pytestmark = pytest.mark.slow  # a pick in the sim cell: started first when run in parallel

def test_the_thin_decagon_of_8_1_is_picked_and_placed_on_its_goal():
    cfg = load_config(None, ["sim.appearance=thin_printed"])
    case = load_scene(DATA / "paper40-8.1.json")
    g = cfg.gripper
    goal_view = sim_goal_view(case, cfg, 1)[1].view
    with make_cell("sim", cfg, scene=case, seed=0) as cell:
        observer = CameraObserver(cell_look(cell, cfg), cfg, goal_view, cell.table.workspace, case, case.name)
        scene, _ = observer.start()
        true_i = case.index("o2")
        seen = int(np.argmin(np.linalg.norm(scene.start_state[:, :2] - case.start_state[true_i, :2], axis=1)))
        obj = scene.objects[seen]
        assert obj.primitive is Primitive.PICK_PLACE and obj.height == pytest.approx(0.015, abs=0.002)
        # the conditions of the failure: no grasp fits the simplified polygon ...
        assert grasp_candidates(obj.polygon, g.cup_spacing_m, g.cup_radius_m) == [], \
            "the simplified polygon takes the cups now: this no longer reproduces 8.1's conditions"
        ex = ActionExecutor(cell.robot, cell.gripper, scene, cfg, observer.top_outlines())
        assert ex.grasps(obj.id)  # ... one fits the measured outline
        report = ex.execute(Action(obj.id, Primitive.PICK_PLACE, np.array([obj.start, obj.goal])), 0)
        assert report.ok, report.message
        err = goal_errors(case, cell.world.state())["o2"]
    assert err.position_m <= cfg.execution.position_tolerance_m and err.angle_rad <= math.radians(3.0)
