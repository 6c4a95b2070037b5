"""Per-scene planning context shared by the planners: rules, sampler, push paths, costs."""
from __future__ import annotations

import math

import numpy as np
import shapely

from remp_robot.config import Config
from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.footprint import place_polygons
from remp_robot.model.plan import Action
from remp_robot.model.pose import interpolate_segment, straight_path
from remp_robot.model.scene import Primitive, Scene
from remp_robot.planning.buffers import FreeSpace
from remp_robot.planning.costs import RobotTimeModel, action_cost
from remp_robot.planning.pushpath import PushPathPlanner
from remp_robot.planning.sampling import PoseSampler


def draw_seed(rng: np.random.Generator) -> int:
    """A seed for a seeded sub-call (e.g. one OMPL query) drawn from ``rng``."""
    return int(rng.integers(1, 2**31 - 1))


class PlanningContext:
    """Everything a planner needs for one scene; built once per process."""

    def __init__(self, scene: Scene, cfg: Config):
        self.scene = scene
        self.cfg = cfg
        self.model = CollisionModel(scene, Rules.planner(cfg.geometry.margin_m, cfg.geometry.push_end_zone_m))
        self.sampler = PoseSampler(self.model, cfg.sampling)
        self.pushes = PushPathPlanner(self.model, cfg.push_path, cfg.planning.clock)
        self.free = FreeSpace(self.model)
        self.robot_time = RobotTimeModel(scene, cfg.robot_time)
        self.pushed = scene.pushed_mask
        self.goal_polys = np.array([place_polygons(o.polygon, o.goal[None])[0] for o in scene.objects], dtype=object)

    @property
    def n(self) -> int:
        return self.scene.n

    def primitive(self, i: int) -> Primitive:
        return Primitive.PUSH if self.pushed[i] else Primitive.PICK_PLACE

    def make_action(self, state: np.ndarray, i: int, target: np.ndarray, seed: int, time_s: float,
                    refine: bool = False) -> Action | None:
        """The action moving object ``i`` to a (valid) ``target``; ``None`` if no push path,
        or if it would end too close to a push (:meth:`PushPathPlanner.ends_clear`)."""
        start = state[i].copy()
        if not self.pushed[i]:
            if not self.pushes.ends_clear(state, i, target)[0]:
                return None
            path = np.array([start, np.asarray(target, dtype=float)])
            return Action(self.scene.objects[i].id, Primitive.PICK_PLACE, path,
                          action_cost(Primitive.PICK_PLACE, path, self.cfg.costs))
        res = self.pushes.plan(state, i, target, time_s, seed, refine=refine)
        if not res.ok:
            return None
        return Action(self.scene.objects[i].id, Primitive.PUSH, res.path,
                      action_cost(Primitive.PUSH, res.path, self.cfg.costs))

    def straight_push(self, state: np.ndarray, i: int, target: np.ndarray) -> Action:
        """The straight push of ``i`` to ``target``, for a caller that has checked it
        (:meth:`PushPathPlanner.straight_valid`): what :meth:`make_action` returns then."""
        path = straight_path(state[i], target)
        return Action(self.scene.objects[i].id, Primitive.PUSH, path, action_cost(Primitive.PUSH, path, self.cfg.costs))

    def swept(self, i: int, path: np.ndarray):
        """The area object ``i``'s footprint sweeps along ``path`` (sampled every 1 cm / 5°)."""
        poses = np.concatenate([interpolate_segment(a, b, 0.01, math.radians(5), include_start=True)
                                for a, b in zip(path[:-1], path[1:])])
        return shapely.union_all(place_polygons(self.model.local[i], poses))

    def region_clear(self, region, j: int, poses: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: object ``j`` at each pose keeps the margin from ``region``."""
        if len(poses) == 0:
            return np.zeros(0, dtype=bool)
        polys = place_polygons(self.model.local[j], poses)
        return ~shapely.dwithin(region, polys, max(self.cfg.geometry.margin_m, 1e-6))

    def goal_overlaps(self, j: int, poses: np.ndarray, among: list[int]) -> np.ndarray:
        """``(k,)`` int: how many goal footprints of ``among`` object ``j`` would cover."""
        if len(poses) == 0 or not among:
            return np.zeros(len(poses), dtype=int)
        polys = place_polygons(self.model.local[j], poses)
        goals = self.goal_polys[among]
        return shapely.intersects(polys[:, None], goals[None, :]).sum(axis=1)
