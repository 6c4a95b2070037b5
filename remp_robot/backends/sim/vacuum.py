"""The simulated VGC-10: two suction cups whose vacuum builds only on a sealed top face.

A cup seals when its tip lies on an object's top face: within ``seal_tolerance_m`` of
the face's height and with the whole cup inside the footprint.  A sealed channel's
vacuum rises to the target with the time constant ``sim.vacuum_rise_s``; an open one
stays near zero.  A confirmed grip is a fixed constraint from the TCP to the object,
limited to the force the cups can hold sideways (vacuum x cup area x shear
coefficient), so a drag that asks for more (a heavy object, a hard acceleration) makes
the object slip; a slip beyond ``slip_tolerance`` breaks the seal: the vacuum drops,
:meth:`holding` turns false and a move that holds the object stops.
"""
from __future__ import annotations

import logging
import math

import numpy as np
import pybullet as p
import shapely
from shapely.geometry import Point, Polygon

from remp_robot.backends.commands import CommandResult, Status, VacuumCommand
from remp_robot.backends.interfaces import Gripper
from remp_robot.backends.sim.objects import object_T, object_tilt
from remp_robot.backends.sim.world import SimWorld
from remp_robot.config import GripperConfig, SimConfig
from remp_robot.geometry.footprint import place_vertices
from remp_robot.model.transform import invert, matrix_to_quat_xyzw, rotation_angle_between

log = logging.getLogger(__name__)

ATMOSPHERE_PA = 101325.0
SEAL_TOLERANCE_M = 0.004
SLIP_TOLERANCE_M = 0.004
SLIP_TOLERANCE_RAD = math.radians(3.0)
LEAK_PCT = 1.0


class SimVacuumGripper(Gripper):
    channels = ("A", "B")
    _cup_link = {"A": "cup_a", "B": "cup_b"}

    def __init__(self, world_source, cfg: GripperConfig, sim: SimConfig):
        self._world_source = world_source  # callable returning the connected SimWorld
        self.cfg = cfg
        self.sim = sim
        self.world: SimWorld | None = None
        self._level = {ch: 0.0 for ch in self.channels}
        self._target = {ch: 0.0 for ch in self.channels}
        self._sealed_on: dict[str, str | None] = {ch: None for ch in self.channels}
        self._constraint: int | None = None
        self.held: str | None = None
        self._T_obj_in_tcp: np.ndarray | None = None
        self.lost_reason: str | None = None

    def connect(self) -> None:
        self.world = self._world_source()
        self.world.add_step_hook(self._on_step)
        self._connected = True

    # --- physics model ------------------------------------------------------------------
    def seal_of(self, channel: str) -> str | None:
        """The object whose top face cup ``channel`` seals on, if any."""
        w = self.world
        tip = w.link_T(self._cup_link[channel])[:3, 3]
        r = self.cfg.cup_radius_m
        for oid, so in w.objects.items():
            if object_tilt(w.client, so.body) > math.radians(2.0):
                continue
            T = object_T(w.client, so.body)
            top = T[2, 3] + so.spec.height
            if abs(tip[2] - (top - self.cfg.press_m)) > SEAL_TOLERANCE_M:
                continue
            pose = np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])
            face = Polygon(place_vertices(so.spec.polygon, pose))
            if shapely.contains(face, Point(tip[0], tip[1]).buffer(r, 16)):
                return oid
        return None

    def _on_step(self) -> None:
        dt = self.world.dt
        k = 1.0 - math.exp(-dt / self.sim.vacuum_rise_s)
        for ch in self.channels:
            self._level[ch] += (self._goal(ch) - self._level[ch]) * k
        if self._constraint is not None:
            self._check_slip()

    def _goal(self, ch: str) -> float:
        """The level channel ``ch``'s vacuum tends to: the target on a seal, a leak on an open cup."""
        return self._target[ch] if self._sealed_on[ch] else (LEAK_PCT if self._target[ch] > 0 else 0.0)

    def _check_slip(self) -> None:
        w = self.world
        T_tcp = w.link_T("tcp")
        T_obj = object_T(w.client, w.objects[self.held].body)
        T_rel = invert(T_tcp) @ T_obj
        drift = float(np.linalg.norm(T_rel[:3, 3] - self._T_obj_in_tcp[:3, 3]))
        turn = rotation_angle_between(T_rel[:3, :3], self._T_obj_in_tcp[:3, :3])
        if drift > SLIP_TOLERANCE_M or turn > SLIP_TOLERANCE_RAD:
            self.lost_reason = (f"grip lost on {self.held}: it slipped {drift * 1e3:.1f} mm / "
                                f"{math.degrees(turn):.1f} deg under the cups")
            log.warning(self.lost_reason)
            self._drop(unseal=True)

    def _drop(self, unseal: bool = False) -> None:
        """Let go of the held object; ``unseal``: every cup's seal is broken too."""
        if self._constraint is not None:
            p.removeConstraint(self._constraint, physicsClientId=self.world.client)
        self._constraint = None
        self.held = None
        if unseal:
            self._sealed_on = dict.fromkeys(self.channels)

    # --- interface ------------------------------------------------------------------------
    def vacuum_pct(self) -> dict[str, float]:
        self._require()
        return {ch: round(v, 2) for ch, v in self._level.items()}

    def holding(self) -> bool:
        self._require()
        return self._constraint is not None and all(
            self._level[ch] >= self.cfg.confirm_pct for ch in self.channels if self._target[ch] > 0)

    def command(self, cmd: VacuumCommand) -> CommandResult:
        self._require()
        w = self.world
        t0 = w.time_s
        deadline = t0 + self.cfg.confirm_timeout_s
        unknown = [ch for ch in cmd.channels if ch not in self.channels]
        if unknown:
            return CommandResult(Status.NO_GRIP, 0.0, f"unknown vacuum channel(s) {unknown} (valid: A, B)")
        if not cmd.on:
            self._drop()
            for ch in cmd.channels:
                self._target[ch] = 0.0
                self._sealed_on[ch] = None
            while w.time_s < deadline and any(self._level[ch] > 0.1 * self.cfg.vacuum_pct for ch in cmd.channels):
                w.step()
            return CommandResult(Status.OK, w.time_s - t0, details={"vacuum_pct": self.vacuum_pct()})
        pct = min(cmd.vacuum_pct, 80.0)
        self.lost_reason = None
        for ch in cmd.channels:
            self._target[ch] = pct
            self._sealed_on[ch] = self.seal_of(ch)
        sealed = {ch: self._sealed_on[ch] for ch in cmd.channels}
        need = list(cmd.channels) if self.cfg.require_both_cups else [ch for ch in cmd.channels if sealed[ch]]
        while w.time_s < deadline and not (need and all(self._level[ch] >= self.cfg.confirm_pct for ch in need)):
            w.step()
        targets = {sealed[ch] for ch in need}
        if not need or any(self._level[ch] < self.cfg.confirm_pct for ch in need) or len(targets) != 1:
            open_cups = [ch for ch in cmd.channels if not sealed[ch]]
            why = (f"cup(s) {', '.join(open_cups)} do not seal on a top face" if open_cups
                   else "the cups seal on different objects")
            return CommandResult(Status.NO_GRIP, w.time_s - t0, f"no grip: {why}",
                                 {"vacuum_pct": self.vacuum_pct()})
        oid = targets.pop()
        so = w.objects[oid]
        T_tcp = w.link_T("tcp")
        T_obj = object_T(w.client, so.body)
        self._T_obj_in_tcp = invert(T_tcp) @ T_obj
        # The suction: a fixed constraint from the TCP link to the object, limited to
        # the cups' holding force.  Frames are relative to each link's centre of mass
        # (the TCP link's is its origin).
        com_in_obj, com_orn = p.getDynamicsInfo(so.body, -1, physicsClientId=w.client)[3:5]
        obj_in_com = p.invertTransform(com_in_obj, com_orn)
        rel = self._T_obj_in_tcp
        self._constraint = p.createConstraint(
            w.robot, w.links["tcp"], so.body, -1, p.JOINT_FIXED, [0, 0, 0],
            parentFramePosition=rel[:3, 3].tolist(), childFramePosition=list(obj_in_com[0]),
            parentFrameOrientation=matrix_to_quat_xyzw(rel[:3, :3]).tolist(),
            childFrameOrientation=list(obj_in_com[1]), physicsClientId=w.client)
        area = math.pi * self.cfg.cup_radius_m ** 2          # the cups' holding force: vacuum x area x shear
        force = sum(self._target[ch] / 100.0 * ATMOSPHERE_PA * area for ch in need) * self.cfg.shear_coefficient
        p.changeConstraint(self._constraint, maxForce=force, erp=0.8, physicsClientId=w.client)
        self.held = oid
        return CommandResult(Status.OK, w.time_s - t0, details={"vacuum_pct": self.vacuum_pct(), "object": oid})
