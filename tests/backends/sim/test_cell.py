"""The PyBullet cell: kinematics, primitives, grip, concave objects, camera (headless)."""
from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
import shapely

from tests.conftest import make_scene, obj, rect
from remp_robot.backends.commands import MoveLinear, Status, VacuumCommand
from remp_robot.backends.interfaces import NotConnectedError
from remp_robot.backends.sim.cell import SimCell
from remp_robot.backends.sim.robot import SimRobot
from remp_robot.model.robot import UR5E
from remp_robot.config import Config, with_overrides
from remp_robot.execution.executor import ActionExecutor
from remp_robot.execution.survey import go_to_survey, grab_frame
from remp_robot.geometry.footprint import place_vertices
from remp_robot.geometry.pose_error import pose_error
from remp_robot.model.plan import Action
from remp_robot.model.scene import Primitive
from remp_robot.model.transform import make_T, quat_xyzw_to_matrix
from remp_robot.perception.cloud import frame_cloud

L_SHAPE = np.array([[-0.06, -0.06], [0.06, -0.06], [0.06, -0.02], [-0.02, -0.02], [-0.02, 0.06], [-0.06, 0.06]])


def _two_objects():
    return make_scene(
        obj("light", rect(0.08, 0.06), [0.20, 0.15, 0.0], [0.55, 0.35, 1.2]),
        obj("heavy", rect(0.12, 0.08), [0.55, 0.15, 0.3], [0.35, 0.38, -0.4], "push"),
    )


def test_urdf_forward_kinematics_match_the_dh_model():
    scene = _two_objects()
    rng = np.random.default_rng(3)
    with SimCell(scene, Config()) as cell:
        w = cell.world
        for _ in range(20):
            q = rng.uniform(-math.pi, math.pi, 6)
            for j in range(6):
                p.resetJointState(w.robot, j, q[j], physicsClientId=w.client)
            ls = p.getLinkState(w.robot, w.links["flange"], computeForwardKinematics=True, physicsClientId=w.client)
            T_world = make_T(quat_xyzw_to_matrix(ls[5]), ls[4])
            T_base = w.T_workspace_in_base @ T_world
            assert np.abs(T_base - UR5E.fk_flange(q)).max() < 1e-5


def test_pick_place_and_push_end_within_5mm_and_3deg():
    scene = _two_objects()
    cfg = Config()
    with SimCell(scene, cfg) as cell:
        ex = ActionExecutor(cell.robot, cell.gripper, scene, cfg)
        pick = Action("light", Primitive.PICK_PLACE, np.array([scene.objects[0].start, scene.objects[0].goal]))
        push = Action("heavy", Primitive.PUSH, np.array([scene.objects[1].start, [0.45, 0.25, 0.0],
                                                         scene.objects[1].goal]))
        for k, action in enumerate((pick, push)):
            report = ex.execute(action, k)
            assert report.ok, report.message
            i = scene.index(action.object_id)
            c = scene.objects[i].polygon.mean(axis=0)
            err = pose_error(c, cell.world.state()[i], action.end)
            assert err.position_m < 0.005 and err.angle_rad < math.radians(3), (action.object_id, err)
            assert report.robot_time_s > 2.0  # simulated seconds, not zero
        kinds = [c["kind"] for c, _ in report.commands]
        assert kinds.count("vacuum") == 2  # grip + release
        # The push kept the object on the table the whole way: never lifted.
        body = cell.world.objects["heavy"].body
        assert p.getBasePositionAndOrientation(body, physicsClientId=cell.world.client)[0][2] < 0.05


def test_a_pushed_object_slides_on_the_table_and_a_too_heavy_one_is_lost():
    scene = make_scene(obj("book", rect(0.12, 0.08), [0.30, 0.25, 0.0], [0.50, 0.25, 0.0], "push"))
    scene = type(scene)(scene.name, scene.workspace,
                        (type(scene.objects[0])(**{**scene.objects[0].__dict__, "mass": 25.0}),))
    cfg = Config()
    with SimCell(scene, cfg) as cell:
        ex = ActionExecutor(cell.robot, cell.gripper, scene, cfg)
        report = ex.execute(Action("book", Primitive.PUSH, np.array([[0.30, 0.25, 0.0], [0.50, 0.25, 0.0]])))
        assert report.status is Status.GRIP_LOST
        assert "slipped" in cell.gripper.lost_reason
        assert not cell.gripper.holding()
        assert cell.world.state()[0][0] < 0.45  # not dragged to the end
        # The drag stopped when the grip went, short of the end of the path (x = 0.50),
        # and the arm backed off upwards.
        moves = [r for c, r in report.commands if c["kind"] == "move_linear"]
        assert [m["status"] for m in moves].count("grip_lost") == 1
        assert cell.world.link_T("tcp")[0, 3] < 0.45


def test_no_grip_when_the_cups_miss_the_top_face():
    scene = _two_objects()
    cfg = Config()
    with SimCell(scene, cfg) as cell:
        ex = ActionExecutor(cell.robot, cell.gripper, scene, cfg)
        # Go down over empty table where the plan (wrongly) believes "light" to be.
        wrong = Action("light", Primitive.PICK_PLACE, np.array([[0.40, 0.45, 0.0], [0.55, 0.35, 1.2]]))
        report = ex.execute(wrong)
        assert report.status is Status.NO_GRIP
        assert "seal" in report.message
        assert np.allclose(cell.world.state()[0], scene.objects[0].start, atol=3e-3)  # untouched


def test_grip_needs_both_cups_unless_configured():
    scene = make_scene(obj("a", rect(0.08, 0.06), [0.30, 0.25, 0.0], [0.30, 0.25, 0.0]))
    for both, expect in ((True, Status.NO_GRIP), (False, Status.OK)):
        cfg = with_overrides(Config(), {"gripper": {"require_both_cups": both}})
        with SimCell(scene, cfg) as cell:
            ex = ActionExecutor(cell.robot, cell.gripper, scene, cfg)
            # Cup A over the object's edge region, cup B beyond it: centre 3 cm off along x.
            pose = ex.tcp_pose([0.30 + 0.04 + 0.005, 0.25], 0.05 - cfg.gripper.press_m, 0.0)
            above = ex.tcp_pose([0.345, 0.25], 0.12, 0.0)
            assert cell.robot.move_linear(MoveLinear((above,))).ok
            assert cell.robot.move_linear(MoveLinear((pose,), speed_m_s=0.1)).ok
            res = cell.gripper.command(VacuumCommand(True))
            assert res.status is expect, res.message


def test_concave_object_collides_as_concave_not_as_its_hull():
    scene = make_scene(obj("L", L_SHAPE, [0.30, 0.25, 0.0], [0.30, 0.25, 0.0]),
                       obj("cube", rect(0.03, 0.03), [0.335, 0.285, 0.0], [0.335, 0.285, 0.0]))
    with SimCell(scene, Config()) as cell:
        w = cell.world
        assert w.objects["L"].pieces == 2
        # A ray into the notch (inside the convex hull, outside the L) reaches the cube or table, not the L.
        hit = p.rayTest([0.30 + 0.02, 0.25 + 0.035, 1.0], [0.32, 0.285, -1.0], physicsClientId=w.client)[0]
        assert hit[0] != w.objects["L"].body
        # A ray onto the L's arm hits it at its top.
        hit = p.rayTest([0.25, 0.25, 1.0], [0.25, 0.25, -1.0], physicsClientId=w.client)[0]
        assert hit[0] == w.objects["L"].body and abs(hit[3][2] - 0.05) < 3e-3  # Bullet's collision margin
        # The cube stands in the notch without touching the L, and stays put.
        w.settle(0.5)
        contacts = p.getContactPoints(w.objects["L"].body, w.objects["cube"].body, physicsClientId=w.client)
        assert contacts == ()
        assert np.allclose(w.state()[1][:2], [0.335, 0.285], atol=1e-4)


def test_camera_backprojects_the_table_to_z0_within_2mm():
    scene = _two_objects()
    for noise in (False, True):
        cfg = with_overrides(Config(), {"sim": {"depth_noise": noise}})
        with SimCell(scene, cfg) as cell:
            assert go_to_survey(cell.robot, cfg, scene.workspace).ok
            frame = grab_frame(cell.camera, cell.robot, cfg)
        assert frame.color.shape == (cfg.camera.height, cfg.camera.width, 3)
        pts = frame_cloud(frame).points  # every pixel with a reading, in the workspace
        z = pts[:, 2]
        xy_in = (pts[:, 0] > 0.01) & (pts[:, 0] < 0.77) & (pts[:, 1] > 0.01) & (pts[:, 1] < 0.51)
        # Table pixels: inside the workspace, away from every object (their sides show too).
        near = shapely.union_all([shapely.Polygon(place_vertices(o.polygon, o.start)).buffer(0.01)
                                  for o in scene.objects])
        table = xy_in.copy()
        table[table] = ~shapely.contains_xy(near, pts[:, 0][table], pts[:, 1][table])
        assert table.sum() > 0.3 * frame.depth_raw.size  # a good part of the image sees bare table
        if noise:
            assert np.median(np.abs(z[table])) < 0.001 and np.percentile(np.abs(z[table]), 95) < 0.002
        else:
            assert np.abs(z[table]).max() < 0.002
        # The top faces of the objects read 5 cm high.
        top = z > 0.03
        assert abs(float(np.median(z[top])) - 0.05) < 0.002


def test_unconnected_backends_raise():
    robot = SimRobot(lambda: None)
    with pytest.raises(NotConnectedError):
        robot.state()
