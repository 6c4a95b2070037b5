"""Looking at the table: the survey pose and a frame with its camera pose filled in.

The camera's pose in the workspace is the robot's flange pose times the hand-eye
transform (``cell.camera_in_flange``), in the table frame (``cell.workspace_in_base``):
calibration values, never the simulator's truth.
"""
from __future__ import annotations

import numpy as np

from remp_robot.backends.commands import CommandResult, MoveJoints, MoveLinear
from remp_robot.backends.interfaces import Camera, Robot
from remp_robot.config import Config
from remp_robot.model.frame import Frame
from remp_robot.model.scene import Workspace
from remp_robot.model.transform import T_to_pose6, invert, make_T, pose6_to_T, xyzyaw_to_T


# The camera looking straight down with its image x along the workspace x axis.
R_DOWN = np.diag([1.0, -1.0, -1.0])


def tcp_in_flange(cfg: Config) -> np.ndarray:
    return make_T(None, [0.0, 0.0, cfg.cell.tcp_length_m])


def tcp_pose_for_camera(cfg: Config, T_camera_in_workspace: np.ndarray) -> tuple[float, ...]:
    """The TCP pose (base frame, UR 6-vector) that puts the camera at a workspace pose,
    by the configured hand-eye and table calibration."""
    T_flange_ws = T_camera_in_workspace @ invert(pose6_to_T(cfg.cell.camera_in_flange))
    T_tcp_base = xyzyaw_to_T(*cfg.cell.workspace_in_base) @ T_flange_ws @ tcp_in_flange(cfg)
    return tuple(float(v) for v in T_to_pose6(T_tcp_base))


def survey_tcp_pose(cfg: Config, workspace: Workspace) -> tuple[float, ...]:
    """The camera ``survey_height_m`` over the table centre, looking straight down."""
    return tcp_pose_for_camera(cfg, make_T(R_DOWN, [workspace.width / 2, workspace.depth / 2,
                                                     cfg.cell.survey_height_m]))


def camera_in_workspace(cfg: Config, tcp_pose_in_base) -> np.ndarray:
    T_flange_base = pose6_to_T(tcp_pose_in_base) @ invert(tcp_in_flange(cfg))
    T_base_ws = invert(xyzyaw_to_T(*cfg.cell.workspace_in_base))
    return T_base_ws @ T_flange_base @ pose6_to_T(cfg.cell.camera_in_flange)


def go_to_survey(robot: Robot, cfg: Config, workspace: Workspace) -> CommandResult:
    """To the survey pose: a joint move to ``cell.survey_q`` (one posture, every time),
    or without one a straight move to :func:`survey_tcp_pose`.  A tool below the travel
    height (a run that stopped mid-push or mid-place) is first lifted straight up, so the
    joint move does not sweep it through the objects."""
    lift = _lift_to_travel_height(robot, cfg)
    if lift is not None and not lift.ok:
        return lift
    if cfg.cell.survey_q is not None:
        return robot.move_joints(MoveJoints(tuple(cfg.cell.survey_q), cfg.cell.survey_joint_speed_rad_s))
    rt = cfg.robot_time
    return robot.move_linear(MoveLinear((survey_tcp_pose(cfg, workspace),), rt.speed_m_s, rt.accel_m_s2))


def _lift_to_travel_height(robot: Robot, cfg: Config) -> CommandResult | None:
    """A vertical ``moveL`` up to the home height when the TCP is below it; None when not needed."""
    pose = np.asarray(robot.state().tcp_pose_in_base, float)
    if not np.isfinite(pose).all():
        return None
    T_ws = xyzyaw_to_T(*cfg.cell.workspace_in_base)
    T = invert(T_ws) @ pose6_to_T(pose)
    z_clear = cfg.robot_time.home_xyz_m[2]
    if T[2, 3] >= z_clear - 1e-3:
        return None
    T[2, 3] = z_clear
    rt = cfg.robot_time
    return robot.move_linear(MoveLinear((tuple(float(v) for v in T_to_pose6(T_ws @ T)),), rt.approach_speed_m_s,
                                        rt.accel_m_s2))


def grab_frame(camera: Camera, robot: Robot, cfg: Config) -> Frame:
    """One camera grab with the arm's pose read at the same moment (the arm is still)."""
    state = robot.state()
    frame = camera.capture()
    T = camera_in_workspace(cfg, state.tcp_pose_in_base)
    return frame.with_pose(T, tcp_pose_in_base=[float(v) for v in state.tcp_pose_in_base],
                           T_camera_in_flange=pose6_to_T(cfg.cell.camera_in_flange).tolist())
