"""Per-scene planning context shared by the planners: rules, sampler, push paths, costs."""
from __future__ import annotations

import logging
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
from remp_robot.planning.corridor_bound import corridor_bound
from remp_robot.planning.costs import RobotTimeModel, action_cost
from remp_robot.planning.pushpath import PushPathPlanner
from remp_robot.planning.sampling import PoseSampler

log = logging.getLogger(__name__)

SEARCH_MAPS = 150  # maps a planner's corridor-bound proof may build (about 50 ms each)


def draw_seed(rng: np.random.Generator) -> int:
    """A seed for a seeded sub-call (e.g. one OMPL query) drawn from ``rng``."""
    return int(rng.integers(1, 2**31 - 1))


def planner_model(scene: Scene, cfg: Config) -> CollisionModel:
    """The collision model the planners plan with: the formats' rules, the configured
    clearance margin and the push end zone."""
    return CollisionModel(scene, Rules.planner(cfg.geometry.margin_m, cfg.geometry.push_end_zone_m))


class PlanningContext:
    """Everything a planner needs for one scene; built once per process."""

    def __init__(self, scene: Scene, cfg: Config):
        self.scene = scene
        self.cfg = cfg
        self.model = planner_model(scene, cfg)
        self.sampler = PoseSampler(self.model, cfg.sampling)
        self.pushes = PushPathPlanner(self.model, cfg.push_path, cfg.planning.clock)
        self.free = FreeSpace(self.model)
        self.robot_time = RobotTimeModel(scene, cfg.robot_time)
        self.pushed = scene.pushed_mask
        self.goal_polys = np.array([place_polygons(o.polygon, o.goal[None])[0] for o in scene.objects], dtype=object)
        self._shortest: dict[tuple[bytes, int], bool] = {}

    def proved_shortest(self, state: np.ndarray, actions: int, lower_bound: int) -> bool:
        """Whether no plan from ``state`` can have fewer than ``actions`` actions: at most
        the ``lower_bound`` given, or (``planning.corridor_bound``) one above it and at
        most the corridor bound under the planner's rules
        (:mod:`remp_robot.planning.corridor_bound`), proved once per state and length with
        at most ``SEARCH_MAPS`` maps.  The corridor bound of the paper's cases is never
        more than one above their lower bound; two above, a proof would have to refute
        two levels of the relaxation, most often in vain."""
        if actions <= lower_bound:
            return True
        if not self.cfg.planning.corridor_bound or actions > lower_bound + 1:
            return False
        key = (np.round(np.asarray(state, dtype=float), 9).tobytes(), actions)
        if key not in self._shortest:
            b = corridor_bound(self.model, state, up_to=actions, max_maps=SEARCH_MAPS)
            self._shortest[key] = b.bound >= actions
            log.info("corridor bound %s %d actions (%d maps%s)", "reaches" if b.bound >= actions else "stays below",
                     actions, b.maps, ", budget spent" if b.stopped == "maps" else "")
        return self._shortest[key]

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
