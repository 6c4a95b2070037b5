"""The safety fence (SafeRobot) around any robot, and the dry-run robot."""
from __future__ import annotations

import math

import numpy as np
import pytest

from remp_robot.backends.commands import MoveJoints, MoveLinear, Status
from remp_robot.backends.dryrun import DryRunRobot
from remp_robot.backends.safety import Fence, SafeRobot
from remp_robot.config import Config, FenceConfig, with_overrides
from remp_robot.errors import ConfigError
from remp_robot.model.robot import UR5E
from remp_robot.model.transform import T_to_pose6, make_T, rot_z

DOWN = (0.0, math.pi, 0.0)  # tool pointing down (rotation vector)
EYE = tuple(tuple(r) for r in np.eye(4))


def box(tool_points_in_tcp=((0.0, 0.0, 0.0),), **limits) -> Fence:
    return Fence(EYE, (-0.2, -0.05, -0.1), (0.2, 0.05, 0.1), FenceConfig(**limits), tool_points_in_tcp)


def guarded(settings: Fence, start=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0), fk=None):
    inner = DryRunRobot(tcp_pose0=start)
    inner.connect()
    return SafeRobot(inner, settings, fk=fk), inner


def test_a_waypoint_outside_is_refused_and_nothing_is_sent():
    robot, inner = guarded(box())
    cmd = MoveLinear(((0.1, 0.0, 0.0, 0, 0, 0), (0.1, 0.0, 0.13, 0, 0, 0)), speed_m_s=0.1)
    res = robot.move_linear(cmd)
    assert res.status is Status.FENCE
    assert res.message == ("refused by the safety fence: waypoint 1 leaves the fence by 30 mm past the box's z max "
                           "face (TCP point [0.1, 0.0, 0.13] in base); nothing was sent")
    assert inner.commands == []
    assert robot.refused and robot.refused[0][0] is cmd


def test_a_turning_tool_point_that_sweeps_out_between_waypoints_is_refused():
    """Both ends inside; mid-turn a point 0.15 m off the TCP swings past y max."""
    s = box(tool_points_in_tcp=((0.0, 0.0, 0.0), (0.15, 0.0, 0.0)))
    robot, inner = guarded(s)
    end = T_to_pose6(make_T(rot_z(math.radians(170))))
    res = robot.move_linear(MoveLinear((tuple(end),), speed_m_s=0.1))
    assert res.status is Status.FENCE
    assert "the segment the current pose -> waypoint 0 at" in res.message and "y max face" in res.message
    assert inner.commands == []
    # the same end pose without the offset point is fine (the TCP itself stays put)
    robot2, inner2 = guarded(box())
    assert robot2.move_linear(MoveLinear((tuple(end),), speed_m_s=0.1)).ok
    assert len(inner2.commands) == 1


def test_a_speed_above_the_cap_is_refused_not_clipped():
    robot, inner = guarded(box(max_linear_speed_m_s=0.3))
    res = robot.move_linear(MoveLinear(((0.0, 0.0, 0.0, 0, 0, 0),), speed_m_s=0.5))
    assert res.status is Status.FENCE
    assert "linear speed 0.5 m/s is above the fence's cap of 0.3 m/s (refused, not clipped)" in res.message
    assert inner.commands == []
    res = robot.move_joints(MoveJoints((0.0,) * 6, speed_rad_s=3.0))
    assert res.status is Status.FENCE and "joint speed 3 rad/s is above the fence's cap" in res.message


def test_a_move_inside_passes_through_unchanged():
    robot, inner = guarded(box())
    cmd = MoveLinear(((0.1, 0.0, 0.0, 0, 0, 0), (-0.1, 0.02, 0.05, 0, 0, 0)), speed_m_s=0.2, blend_m=0.01)
    assert robot.move_linear(cmd).ok
    assert inner.commands == [cmd]


def test_a_start_outside_the_box_may_come_back_in():
    robot, inner = guarded(box(), start=(0.0, 0.0, 0.3, 0, 0, 0))
    assert robot.move_linear(MoveLinear(((0.0, 0.0, 0.05, 0, 0, 0),))).ok


def test_workspace_box_and_joint_moves_through_the_ur5e_model():
    cfg = Config()
    cell = cfg.cell
    s = Fence.around_table(cfg)
    fk = UR5E.with_tool(cell.tcp_length_m).fk_tcp
    home = np.array(cell.home_q)
    robot, inner = guarded(s, start=tuple(T_to_pose6(fk(home))), fk=fk)
    inner._q = home.copy()
    assert robot.move_joints(MoveJoints(tuple(home + 0.05), speed_rad_s=1.0)).ok
    up = home.copy()
    up[1], up[2] = -math.pi / 2, 0.0          # arm straight up: TCP ~1 m above the base
    res = robot.move_joints(MoveJoints(tuple(up), speed_rad_s=1.0))
    assert res.status is Status.FENCE and "the joint move at" in res.message and "z max face" in res.message
    assert len(inner.commands) == 1
    # a TCP pose over the table's far corner + margin is out on x/y
    far = MoveLinear(((0.39 - 0.9, -0.24 - 0.3, 0.2) + DOWN,))
    assert robot.move_linear(far).status is Status.FENCE


def test_the_cell_fence_is_the_configured_table_grown_by_the_margin():
    cfg = with_overrides(Config(), {"cell": {"workspace_size_m": [1.0, 0.6], "fence_margin_m": 0.05,
                                             "fence_max_z_m": 0.3}})
    f = Fence.around_table(cfg)
    assert f.lo.tolist() == [-0.05, -0.05, cfg.fence.min_z_m] and f.hi.tolist() == [1.05, 0.65, 0.3]
    assert np.allclose(f.T_box_in_base[:3, 3], cfg.cell.workspace_in_base[:3])


def test_fence_boxes_validate():
    with pytest.raises(ConfigError, match="lo < hi"):
        Fence(EYE, (0, 0, 0), (1, 0, 1))


def test_dry_run_records_and_reports_the_last_commanded_pose():
    fk = UR5E.with_tool(0.16).fk_tcp
    robot = DryRunRobot(fk=fk)
    with robot:
        a = MoveLinear(((0.4, -0.1, 0.2) + DOWN,))
        assert robot.move_linear(a).ok
        assert list(robot.state().tcp_pose_in_base) == list(a.poses[0])
        q = (0.1, -1.2, 1.0, -1.4, -1.57, 0.0)
        assert robot.move_joints(MoveJoints(q)).ok
        st = robot.state()
        assert list(st.q) == list(q) and st.mode == "dry_run"
        assert np.allclose(st.tcp_pose_in_base[:3], fk(np.array(q))[:3, 3])
    assert robot.commands[0] is a and len(robot.commands) == 2
