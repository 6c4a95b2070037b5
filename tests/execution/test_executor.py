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


class _SealsOnTry(DryRunGripper):
    """The cups seal from the ``n``-th vacuum-on (1-based) on; before that they do not."""

    def __init__(self, n: int):
        super().__init__()
        self.n, self.tries = n, 0

    def command(self, cmd: VacuumCommand) -> CommandResult:
        super().command(cmd)
        if cmd.on:
            self.tries += 1
            if self.tries < self.n:
                return CommandResult(Status.NO_GRIP, 0.0, "no grip: cup(s) A do not seal on a top face")
        return CommandResult(Status.OK, 0.0)


def _cup_spots(robot) -> np.ndarray:
    """The cups' two contact points (workspace xy) of the last press onto a face."""
    T = _ws(robot.commands[2].poses[-1])
    half = Config().gripper.cup_spacing_m / 2
    return np.stack([T[:2, 3] + T[:2, 0] * half, T[:2, 3] - T[:2, 0] * half])


def test_after_a_seal_that_failed_the_next_try_puts_the_cups_elsewhere():
    gripper = _SealsOnTry(2)
    robot, gripper, ex = _cell(gripper)
    a = Action("box", Primitive.PICK_PLACE, np.array([SCENE.objects[0].start, SCENE.objects[0].goal]))
    first = ex.execute(a, 0)
    assert first.status is Status.NO_GRIP and first.grasp == 0
    spots0 = _cup_spots(robot)
    robot.commands.clear()
    second = ex.execute(a, 1)
    assert second.ok and second.grasp == 1
    spots1 = _cup_spots(robot)
    moved = min(np.linalg.norm(spots1 - spots0, axis=1).max(), np.linalg.norm(spots1[::-1] - spots0, axis=1).max())
    assert moved >= 0.003  # another spot on the face, not the same press again
    third = ex.execute(a, 2)
    assert third.ok and third.grasp == 1  # a grasp that held is kept


def test_when_every_grasp_has_failed_to_seal_the_action_is_refused_without_a_command():
    robot, gripper, ex = _cell(_SealsOnTry(10 ** 6))
    a = Action("box", Primitive.PICK_PLACE, np.array([SCENE.objects[0].start, SCENE.objects[0].goal]))
    fits = len(ex.grasps("box"))
    assert fits >= 2
    assert all(ex.execute(a, k).grasp == k for k in range(fits))
    sent = len(robot.commands)
    last = ex.execute(a, fits)
    assert last.status is Status.NO_GRIP and last.grasp is None and last.commands == [] and len(robot.commands) == sent
    assert last.message == f"box: the cups did not seal at any of the {fits} grasps that fit its top face"


def test_grasps_are_fitted_to_the_measured_outline_where_one_is_given():
    # the simplified polygon is a little short for the cups' 60 mm span; the outline is not
    narrow = make_scene(obj("card", rect(0.061, 0.026), [0.2, 0.2, 0.0], [0.3, 0.2, 0.0]))
    a = Action("card", Primitive.PICK_PLACE, np.array([[0.2, 0.2, 0.0], [0.3, 0.2, 0.0]]))
    robot, gripper = DryRunRobot(), DryRunGripper()
    robot.connect()
    gripper.connect()
    assert ActionExecutor(robot, gripper, narrow, Config()).execute(a).status is Status.NO_GRIP
    ex = ActionExecutor(robot, gripper, narrow, Config(), {"card": rect(0.066, 0.026)})
    report = ex.execute(a)
    assert report.ok and report.grasp == 0
    assert abs(math.remainder(ex.grasps("card")[0].phi, math.pi)) < 1e-9  # the cups along the long side
