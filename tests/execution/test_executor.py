"""The executor: plan actions as commands, on recording backends (no simulator)."""
from __future__ import annotations

import math

import numpy as np

from tests.conftest import make_scene, obj, rect
from remp_robot.backends.commands import CommandResult, MoveLinear, Status, VacuumCommand
from remp_robot.backends.dryrun import DryRunGripper, DryRunRobot
from remp_robot.config import Config
from remp_robot.execution.executor import ActionExecutor
from remp_robot.model.plan import Action
from remp_robot.model.scene import Primitive
from remp_robot.model.transform import pose6_to_T, xyzyaw_to_T

SCENE = make_scene(obj("box", rect(0.08, 0.06), [0.20, 0.15, 0.0], [0.55, 0.35, 1.0]),
                   obj("book", rect(0.12, 0.08), [0.55, 0.15, 0.0], [0.35, 0.20, 0.0], "push", height=0.03))


def _cell(gripper=None):
    robot, gripper = DryRunRobot(), gripper or DryRunGripper()
    robot.connect()
    gripper.connect()
    return robot, gripper, ActionExecutor(robot, gripper, SCENE, Config())


def _ws(pose6) -> np.ndarray:
    """A TCP pose in the workspace frame (4x4)."""
    return np.linalg.inv(xyzyaw_to_T(*Config().cell.workspace_in_base)) @ pose6_to_T(pose6)


def test_a_pick_and_place_grips_on_the_top_face_lifts_over_the_tallest_and_lowers_at_the_goal():
    robot, gripper, ex = _cell()
    a = Action("box", Primitive.PICK_PLACE, np.array([SCENE.objects[0].start, SCENE.objects[0].goal]))
    report = ex.execute(a, 3)
    assert report.ok and report.index == 3 and report.primitive == "pick_place"
    kinds = [c["kind"] for c, _ in report.commands]
    # up to travel height (the arm starts low), over the object, down, grip, lift, carry, lower, release, up
    assert kinds == ["move_linear"] * 3 + ["vacuum"] + ["move_linear"] * 3 + ["vacuum", "move_linear"]
    moves = [_ws(m.poses[-1]) for m in robot.commands]
    cfg = Config()
    assert math.isclose(moves[2][2, 3], 0.05 - cfg.gripper.press_m)                      # on the top face
    assert math.isclose(moves[3][2, 3], 0.05 + 0.05 + cfg.robot_time.lift_clearance_m)   # underside clears the tallest
    assert np.allclose(moves[4][:2, 3], moves[5][:2, 3]) and moves[5][2, 3] < 0.06         # lowered at the goal
    turn = math.atan2(moves[5][1, 0], moves[5][0, 0]) - math.atan2(moves[2][1, 0], moves[2][0, 0])
    assert math.isclose(math.remainder(turn - 1.0, math.pi), 0.0, abs_tol=1e-9)           # the wrist turned 1 rad
    assert [c.on for c in gripper.commands] == [True, False]


def test_a_push_drags_the_whole_path_at_table_height_in_one_blended_move():
    robot, gripper, ex = _cell()
    path = np.array([SCENE.objects[1].start, [0.45, 0.18, 0.0], SCENE.objects[1].goal])
    report = ex.execute(Action("book", Primitive.PUSH, path))
    assert report.ok
    drag = [m for m in robot.commands if isinstance(m, MoveLinear) and len(m.poses) == 2][0]
    assert drag.speed_m_s == Config().robot_time.push_speed_m_s and drag.blend_m > 0
    assert all(abs(_ws(p)[2, 3] - (0.03 - Config().gripper.press_m)) < 1e-9 for p in drag.poses)


class _NoSeal(DryRunGripper):
    def command(self, cmd: VacuumCommand) -> CommandResult:
        super().command(cmd)
        return CommandResult(Status.NO_GRIP if cmd.on else Status.OK, 0.0, "cups do not seal")


def test_a_grip_that_does_not_seal_releases_and_backs_off_upwards():
    robot, gripper, ex = _cell(_NoSeal())
    a = Action("box", Primitive.PICK_PLACE, np.array([SCENE.objects[0].start, SCENE.objects[0].goal]))
    report = ex.execute(a)
    assert report.status is Status.NO_GRIP and "cups do not seal" in report.message
    assert [c.on for c in gripper.commands] == [True, False]                 # the valve closed again
    assert _ws(robot.commands[-1].poses[-1])[2, 3] > 0.09                    # and the arm went back up


def test_an_object_the_cups_do_not_fit_is_refused_before_any_command():
    tiny = make_scene(obj("pin", rect(0.01, 0.01), [0.2, 0.2, 0.0], [0.3, 0.2, 0.0]))
    robot, gripper = DryRunRobot(), DryRunGripper()
    report = ActionExecutor(robot, gripper, tiny, Config()).execute(
        Action("pin", Primitive.PICK_PLACE, np.array([[0.2, 0.2, 0.0], [0.3, 0.2, 0.0]])))
    assert report.status is Status.NO_GRIP and report.commands == [] and robot.commands == []
