"""How far objects are from where they should be, symmetric footprints included."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.footprint import place_vertices, turn_displacement_m
from remp_robot.model.pose import angle_diff
from remp_robot.model.scene import Scene


@dataclass(frozen=True)
class PoseError:
    """Distance between the footprints' centroids (m) and the smallest turn (rad) onto
    the target or one of its equivalents under the footprint's rotational symmetry."""

    position_m: float
    angle_rad: float

    def within(self, tol_m: float, tol_rad: float) -> bool:
        return self.position_m <= tol_m and self.angle_rad <= tol_rad


def _centroid(c: np.ndarray, pose) -> np.ndarray:
    return place_vertices(np.asarray(c, dtype=float)[None], pose)[0]


def goal_errors(scene: Scene, state: np.ndarray) -> dict[str, PoseError]:
    """Every object's error against its goal, for the ``(n, 3)`` ``state``."""
    model = CollisionModel(scene, Rules.formats())
    return {o.id: pose_error(model.centroids[i], state[i], model.nearest_goal(i, state[i]))
            for i, o in enumerate(scene.objects)}


def pose_error(centroid_local: np.ndarray, pose, target) -> PoseError:
    """Error of one object at ``pose`` against exactly ``target`` (no symmetry)."""
    d = float(np.linalg.norm(_centroid(centroid_local, pose) - _centroid(centroid_local, target)))
    return PoseError(d, abs(float(angle_diff(pose[2], target[2]))))


def turn_ambiguities(polygon: np.ndarray, tol_m: float, max_order: int = 8) -> tuple[float, ...]:
    """Turns about the footprint's centroid in (0, 2 pi) (of the orders 2..``max_order``)
    that move no point of its outline further than ``tol_m`` from the outline (Hausdorff):
    a camera that sees only the outline cannot tell the footprint from itself so turned.
    Exact symmetries are among them."""
    found: set[float] = set()
    for order in range(2, max_order + 1):
        for k in range(1, order):
            a = round(2 * math.pi * k / order, 12)
            if a not in found and turn_displacement_m(polygon, a) <= tol_m:
                found.add(a)
    return tuple(sorted(found))


def goal_errors_up_to_turns(scene: Scene, state: np.ndarray, tol_m: float
                            ) -> tuple[dict[str, PoseError], list[str]]:
    """:func:`goal_errors`, but an object whose outline a turn leaves within ``tol_m`` of
    itself (:func:`turn_ambiguities`) is also measured against its goal footprint so turned
    (about the goal's centroid): the goal's footprint, not an angle no outline shows.
    Also returns the ids whose error is smaller so (the verdicts that used a turn)."""
    errors = goal_errors(scene, state)
    turned = []
    for i, o in enumerate(scene.objects):
        c = np.asarray(shapely.Polygon(o.polygon).centroid.coords[0])
        goal_c = _centroid(c, o.goal)
        best = errors[o.id]
        for a in turn_ambiguities(o.polygon, tol_m):
            th = float(o.goal[2]) + a
            R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
            alt = np.array([*(goal_c - R @ c), th])
            e = pose_error(c, state[i], alt)
            if e.angle_rad < best.angle_rad:
                best = e
        if best is not errors[o.id]:
            errors[o.id] = best
            turned.append(o.id)
    return errors, turned
