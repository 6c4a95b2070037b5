"""Run a plan's actions on a robot + gripper backend (sim or the lab cell alike).

A pick-n-place: up to travel height, over the object, down onto its top face, grip
(confirmed from the vacuum), lift until the object clears the tallest other object by
the lift clearance, carry it over the place pose (the wrist turning on the way), lower
it to just above the table, release, back up.  A push: over the object, down, grip,
drag along the planned waypoints at table height in one blended move, release, up.
Moves that hold an object stop the moment the grip is lost.  Every command and its
result is kept in the action's report, in order, exactly as sent.

Where the cups go: the grasps that fit the object's top face (:func:`choose_grasps` on
its measured outline where the caller gives one -- a perceived object's dense contour,
not the simplified polygon whose chords cut up to the simplification tolerance into the
face --, else on its polygon), the best first.  When the cups do not seal, the next
action on that object uses the next of them (another spot, not the same press again);
when every one has failed the action is refused without a command.  Where nothing fits
with :data:`~remp_robot.geometry.grasp.MIN_CLEARANCE_M`, grasps with
:data:`TIGHT_CLEARANCE_M` are tried.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from remp_robot.backends.commands import CommandResult, MoveJoints, MoveLinear, Status, VacuumCommand
from remp_robot.backends.interfaces import Gripper, Robot
from remp_robot.config import Config
from remp_robot.geometry.footprint import place_vertices
from remp_robot.geometry.grasp import Grasp, choose_grasps
from remp_robot.model.plan import Action
from remp_robot.model.pose import angle_diff, wrap_angle
from remp_robot.model.scene import Primitive, Scene
from remp_robot.model.transform import T_to_pose6, make_T, pose6_to_T, rot_x, rot_z, xyzyaw_to_T

log = logging.getLogger(__name__)

PLACE_DROP_M = 0.001  # a placed object is released this far above the table
GRASPS_PER_OBJECT = 4  # distinct grasps tried on one object, one after each failed seal
TIGHT_CLEARANCE_M = 0.001  # cup rim to edge, only where nothing fits with the usual clearance


@dataclass
class ActionReport:
    """How one action went: status, robot time, and every command with its result."""

    index: int
    object_id: str
    primitive: str
    status: Status
    message: str = ""
    robot_time_s: float = 0.0
    commands: list[tuple[dict, dict]] = field(default_factory=list)
    grasp: int | None = None  # which of the object's grasps the cups were put on (None: none tried)
    command_times_ns: list[int] = field(default_factory=list)  # when each command came back (wall clock)

    @property
    def ok(self) -> bool:
        return self.status.ok

    def to_dict(self) -> dict:
        return {"index": self.index, "object": self.object_id, "primitive": self.primitive,
                "status": self.status.value, "message": self.message, "robot_time_s": self.robot_time_s,
                "commands": [{"command": c, "result": r} for c, r in self.commands]}


class _Failed(Exception):
    def __init__(self, result: CommandResult):
        self.result = result


class ActionExecutor:
    """Turns :class:`Action` objects into commands for ``robot`` and ``gripper``.

    ``T_workspace_in_base`` comes from the table calibration (``cell.workspace_in_base``);
    speeds, heights and vacuum from the config (``robot_time``, ``gripper``).
    ``outlines``: per object id, the measured outline of its top face in the object
    frame (a perceived object's dense contour); the grasps are fitted to it instead of
    the scene's polygon.
    """

    def __init__(self, robot: Robot, gripper: Gripper, scene: Scene, cfg: Config,
                 outlines: Mapping[str, np.ndarray] | None = None):
        self.robot = robot
        self.gripper = gripper
        self.scene = scene
        self.cfg = cfg
        self.T_ws_in_base = xyzyaw_to_T(*cfg.cell.workspace_in_base)
        self.heights = {o.id: o.height for o in scene.objects}
        self.tallest = max(self.heights.values()) if self.heights else 0.0
        outlines = outlines or {}
        self._grasps: dict[str, list[Grasp]] = {o.id: self._fit(outlines.get(o.id, o.polygon)) for o in scene.objects}
        self._failed_seals: dict[str, int] = {o.id: 0 for o in scene.objects}
        self.travel_z = self.tallest + cfg.robot_time.lift_clearance_m

    def _fit(self, outline: np.ndarray) -> list[Grasp]:
        g = self.cfg.gripper
        for clearance in (None, TIGHT_CLEARANCE_M):
            kw = {} if clearance is None else {"min_clearance": clearance}
            found = choose_grasps(outline, g.cup_spacing_m, g.cup_radius_m, GRASPS_PER_OBJECT,
                                  both_cups=g.require_both_cups, **kw)
            if found:
                return found
        return []

    def grasps(self, object_id: str) -> list[Grasp]:
        """The object's grasps, best first (the ones to try, in order)."""
        return list(self._grasps[object_id])

    # --- poses ---------------------------------------------------------------------------
    def tcp_pose(self, xy, z: float, yaw: float) -> tuple[float, ...]:
        """UR 6-vector of the TCP at workspace ``(x, y, z)``, tool down, cup axis at ``yaw``."""
        T = make_T(rot_z(yaw) @ rot_x(math.pi), [float(xy[0]), float(xy[1]), z])
        return tuple(float(v) for v in T_to_pose6(self.T_ws_in_base @ T))

    def grasp_point(self, object_id: str, pose) -> tuple[np.ndarray, float]:
        """Workspace xy of the cups' centre and the cup-axis yaw for the object at ``pose``."""
        g = self._grasps[object_id][self._failed_seals[object_id]]
        return place_vertices(np.array([[g.x, g.y]]), pose)[0], float(pose[2] + g.phi)

    def _yaw_family(self, yaw0: float, turn: float) -> float:
        """The two cups are interchangeable: pick yaw0 or yaw0 + pi, whichever keeps the
        wrist nearest its home orientation over the whole action (joint-range safety)."""
        return min((float(wrap_angle(yaw0 + k)) for k in (0.0, math.pi)), key=lambda y: max(abs(y), abs(y + turn)))

    # --- running -------------------------------------------------------------------------
    def _send(self, report: ActionReport, cmd, watch=None) -> CommandResult:
        if isinstance(cmd, VacuumCommand):
            res = self.gripper.command(cmd)
        else:
            res = self.robot.execute(cmd, watch)
        report.commands.append((cmd.to_dict(), res.to_dict()))
        report.command_times_ns.append(time.time_ns())
        report.robot_time_s += res.duration_s
        if not res.ok:
            if isinstance(cmd, VacuumCommand) and cmd.on and res.status is Status.NO_GRIP:
                self._seal_failed(report)
            raise _Failed(res)
        return res

    def _seal_failed(self, report: ActionReport) -> None:
        """The cups are on the face and did not seal: the next try goes to the next grasp."""
        oid = report.object_id
        g = self._grasps[oid][self._failed_seals[oid]]
        self._failed_seals[oid] += 1
        left = len(self._grasps[oid]) - self._failed_seals[oid]
        log.info("%s: the cups did not seal at grasp %d (x=%.1f mm, y=%.1f mm, %.0f deg in its frame); %s",
                 oid, report.grasp, g.x * 1e3, g.y * 1e3, math.degrees(g.phi),
                 f"the next try uses grasp {report.grasp + 1}" if left else "no other grasp fits its top face")

    def _move(self, report: ActionReport, xy, z: float, yaw: float, speed: float | None = None, watch=None) -> None:
        """One straight TCP move to workspace ``(x, y, z)`` at ``yaw`` (default: at the approach speed)."""
        rt = self.cfg.robot_time
        self._send(report, MoveLinear((self.tcp_pose(xy, z, yaw),), rt.approach_speed_m_s if speed is None else speed,
                                      rt.accel_m_s2), watch)

    def _up_to(self, report: ActionReport, z: float) -> None:
        tcp = self.robot.state().tcp_pose_in_base
        T = np.linalg.inv(self.T_ws_in_base) @ pose6_to_T(tcp)
        if T[2, 3] < z - 1e-4:
            self._move(report, T[:2, 3], z, math.atan2(T[1, 0], T[0, 0]))

    def execute(self, action: Action, index: int = 0) -> ActionReport:
        report = ActionReport(index, action.object_id, action.primitive.value, Status.OK)
        oid = action.object_id
        tried, fits = self._failed_seals[oid], len(self._grasps[oid])
        if tried >= fits:  # nothing sent
            report.status = Status.NO_GRIP
            report.message = (f"{oid}: the cups did not seal at any of the {fits} grasps that fit its top face" if fits
                              else f"{oid}: the two cups do not fit on its top face")
            return report
        report.grasp = tried
        try:
            self.primitives[action.primitive](self, action, report)
        except _Failed as f:
            report.status = f.result.status
            report.message = f"{action.object_id}: {f.result.message or f.result.status.value}"
            self._recover(report)
        return report

    def _recover(self, report: ActionReport) -> None:
        """After a failure: keep holding (dropping is worse) unless the grip is already
        gone; on the sim or after a no-grip, back off upwards."""
        if report.status in (Status.NO_GRIP, Status.GRIP_LOST, Status.UNREACHABLE):
            try:
                if report.status is not Status.UNREACHABLE:
                    res = self.gripper.command(VacuumCommand(False))
                    report.commands.append((VacuumCommand(False).to_dict(), res.to_dict()))
                    report.command_times_ns.append(time.time_ns())
                self._up_to(report, self.travel_z)
            except _Failed:
                pass

    def _approach(self, report: ActionReport, action: Action, yaw: float, xy) -> float:
        g = self.cfg.gripper
        self._up_to(report, self.travel_z)
        self._move(report, xy, self.travel_z, yaw, self.cfg.robot_time.speed_m_s)
        grip_z = self.heights[action.object_id] - g.press_m
        self._move(report, xy, grip_z, yaw)
        self._send(report, VacuumCommand(True, ("A", "B"), g.vacuum_pct))
        return grip_z

    def _pick_place(self, action: Action, report: ActionReport) -> None:
        p0, p1 = action.path[0], action.path[-1]
        turn = float(angle_diff(p0[2], p1[2]))
        xy0, yaw0 = self.grasp_point(action.object_id, p0)
        yaw0 = self._yaw_family(yaw0, turn)
        xy1, _ = self.grasp_point(action.object_id, p1)
        yaw1 = yaw0 + turn
        h = self.heights[action.object_id]
        grip_z = self._approach(report, action, yaw0, xy0)
        watch = self.gripper.grip_watch
        carry_z = self.travel_z + h
        self._move(report, xy0, carry_z, yaw0, watch=watch)
        self._move(report, xy1, carry_z, yaw1, self.cfg.robot_time.speed_m_s, watch)
        self._move(report, xy1, grip_z + PLACE_DROP_M, yaw1, watch=watch)
        self._send(report, VacuumCommand(False))
        self._move(report, xy1, self.travel_z, yaw1)

    def _push(self, action: Action, report: ActionReport) -> None:
        rt = self.cfg.robot_time
        path = np.asarray(action.path, dtype=float)
        turns = [float(angle_diff(a[2], b[2])) for a, b in zip(path[:-1], path[1:])]
        xy0, yaw0 = self.grasp_point(action.object_id, path[0])
        yaw0 = self._yaw_family(yaw0, float(np.sum(turns)))
        grip_z = self._approach(report, action, yaw0, xy0)
        poses, yaw = [], yaw0
        for pose, turn in zip(path[1:], turns):
            yaw += turn
            xy, _ = self.grasp_point(action.object_id, pose)
            poses.append(self.tcp_pose(xy, grip_z, yaw))
        self._send(report, MoveLinear(tuple(poses), rt.push_speed_m_s, rt.push_accel_m_s2, blend_m=0.005),
                   self.gripper.grip_watch)
        self._send(report, VacuumCommand(False))
        self._move(report, xy, self.travel_z, yaw)

    def go_home(self) -> CommandResult:
        return self.robot.move_joints(MoveJoints(tuple(self.cfg.cell.home_q)))

    # a new primitive is a method taking (action, report) and an entry here
    primitives = {Primitive.PICK_PLACE: _pick_place, Primitive.PUSH: _push}
