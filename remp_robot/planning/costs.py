"""The two cost notions of a plan.

* :func:`action_cost`: the planners' unitless cost (the paper's "Euclidean distance plus
  a fixed cost per primitive", with the authors' constants, see :class:`CostConfig`).
  Search and rewards use it.
* :class:`RobotTimeModel`: the predicted execution time of an action sequence on the
  UR5e + VGC-10 cell, in seconds; what ``robot_time_s`` in a plan means.  See
  ``docs/robot-time.md`` for the motion model.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from remp_robot.config import CostConfig, RobotTimeConfig
from remp_robot.model.plan import Action
from remp_robot.model.pose import angle_diff, path_length_xy, path_rotation
from remp_robot.model.scene import Primitive, Scene


def straight_move_costs(primitive: Primitive, start: np.ndarray, targets: np.ndarray,
                        cfg: CostConfig) -> np.ndarray:
    """``(k,)`` costs of moving from ``start`` to each of ``targets`` (``(k, 3)``).

    Exact for pick-n-place; for a push it is the cost of the straight push, a lower
    bound on any push path to that target.
    """
    targets = np.atleast_2d(np.asarray(targets, dtype=float))
    d = np.hypot(targets[:, 0] - start[0], targets[:, 1] - start[1])
    if primitive is Primitive.PUSH:
        return cfg.push_fixed + cfg.push_per_m * d
    r = np.abs(angle_diff(start[2], targets[:, 2]))
    return cfg.pick_fixed + cfg.pick_per_m * np.maximum(d, cfg.pick_rot_m_per_rad * r)


def pick_place_cost(a: np.ndarray, b: np.ndarray, cfg: CostConfig) -> float:
    return float(straight_move_costs(Primitive.PICK_PLACE, np.asarray(a, dtype=float), b, cfg)[0])


def push_cost(path: np.ndarray, cfg: CostConfig) -> float:
    return cfg.push_fixed + cfg.push_per_m * path_length_xy(path)


def action_cost(primitive: Primitive, path: np.ndarray, cfg: CostConfig) -> float:
    if primitive is Primitive.PICK_PLACE:
        return pick_place_cost(path[0], path[-1], cfg)
    return push_cost(path, cfg)


def trapezoid_time(distance: float, v_max: float, a_max: float) -> float:
    """Time to travel ``distance`` from rest to rest with speed and acceleration limits."""
    distance = abs(distance)
    if distance <= 0:
        return 0.0
    d_ramp = v_max * v_max / a_max  # accelerate + decelerate to and from v_max
    if distance <= d_ramp:
        return 2.0 * math.sqrt(distance / a_max)
    return 2.0 * v_max / a_max + (distance - d_ramp) / v_max


class RobotTimeModel:
    """Predicted time of pick-n-place and push actions on the cell (seconds).

    A pick-n-place: travel at carry height to above the object, descend to it, grip,
    lift to carry height, travel to above the place pose (turning the wrist on the
    way), descend, release, ascend.  A push: travel to above the object, descend, grip,
    drag along the path at the push speed (translation and rotation in step), release,
    ascend.  The arm starts at ``home`` and (optionally) returns there at the end.
    Travel segments are straight Cartesian moves with trapezoidal profiles.
    """

    def __init__(self, scene: Scene, cfg: RobotTimeConfig):
        self.cfg = cfg
        self.heights = {o.id: o.height for o in scene.objects}
        self.travel_z = max(self.heights.values()) + cfg.lift_clearance_m
        self.home = np.array(cfg.home_xyz_m, dtype=float)

    def _move(self, a: np.ndarray, b: np.ndarray, rot: float = 0.0) -> float:
        c = self.cfg
        lin = trapezoid_time(float(np.linalg.norm(np.asarray(b) - np.asarray(a))), c.speed_m_s, c.accel_m_s2)
        return max(lin, abs(rot) / c.wrist_speed_rad_s)

    def _vertical(self, dz: float) -> float:
        c = self.cfg
        return trapezoid_time(dz, c.approach_speed_m_s, c.accel_m_s2)

    def action_time(self, action: Action, tcp_from: np.ndarray) -> tuple[float, np.ndarray]:
        """Time of one action starting with the TCP at ``tcp_from``; returns (time, tcp after)."""
        c = self.cfg
        h = self.heights[action.object_id]
        p0, p1 = action.path[0], action.path[-1]
        above0 = np.array([p0[0], p0[1], self.travel_z])
        above1 = np.array([p1[0], p1[1], self.travel_z])
        t = self._move(tcp_from, above0)
        grip_z = h
        t += self._vertical(self.travel_z - grip_z) + c.vacuum_on_s
        if action.primitive is Primitive.PICK_PLACE:
            carry_z = self.travel_z + h  # the carried object's underside clears the tallest one
            t += self._vertical(carry_z - grip_z)
            t += self._move(above0, above1, float(angle_diff(p0[2], p1[2])))
            t += self._vertical(carry_z - grip_z)
        else:
            length = path_length_xy(action.path)
            rot = path_rotation(action.path)
            lin = trapezoid_time(length, c.push_speed_m_s, c.push_accel_m_s2)
            # Each waypoint is a blended corner: one profile over the whole length.
            t += max(lin, rot / c.wrist_speed_rad_s)
        t += c.vacuum_off_s + self._vertical(self.travel_z - grip_z)
        return t, above1

    def plan_time(self, actions: Sequence[Action]) -> float:
        """Predicted execution time of a whole sequence, from home (and back)."""
        tcp = self.home
        total = 0.0
        for a in actions:
            dt, tcp = self.action_time(a, tcp)
            total += dt
        if actions and self.cfg.return_home:
            total += self._move(tcp, self.home)
        return total
