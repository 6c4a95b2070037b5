"""How far objects are from where they should be, symmetric footprints included."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.footprint import place_vertices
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
