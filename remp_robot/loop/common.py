"""What both loops share: when the table counts as done, and the state to plan from."""
from __future__ import annotations

import numpy as np

from remp_robot.config import Config
import logging
import math

from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.geometry.plan_check import check_plan
from remp_robot.geometry.pose_error import PoseError
from remp_robot.model.plan import Action, Plan
from remp_robot.model.pose import angle_diff, pose_distance
from remp_robot.model.scene import Scene

log = logging.getLogger(__name__)


def _tolerance(cfg: Config) -> tuple[float, float]:
    return cfg.execution.position_tolerance_m, cfg.execution.angle_tolerance_rad


def all_within(errors: dict[str, PoseError], cfg: Config) -> bool:
    """Every object within the execution tolerance of its goal."""
    tol_m, tol_rad = _tolerance(cfg)
    return all(e.within(tol_m, tol_rad) for e in errors.values())


def snap_to_goal(scene: Scene, state: np.ndarray, errors: dict[str, PoseError], cfg: Config) -> np.ndarray:
    """The state to plan from: objects within the execution tolerance of their goal are
    put exactly on it, so the planner (whose at-goal test is IoU >= 0.99, sub-millimetre
    for small objects) does not spend actions polishing what the robot cannot improve.
    An object is left where it is if snapping it would touch another object."""
    tol_m, tol_rad = _tolerance(cfg)
    model = CollisionModel(scene, Rules.formats())
    out = np.array(state, dtype=float, copy=True)
    for i, o in enumerate(scene.objects):
        if errors[o.id].within(tol_m, tol_rad):
            trial = out.copy()
            trial[i] = model.nearest_goal(i, out[i])
            if not any(i in pair for pair in model.state_conflicts(trial)):
                out = trial
    return out


def still_fits(here: Scene, pending: list[Action], cfg: Config) -> list[Action]:
    """The rest of a plan, if it still fits the state ``here`` starts in; else ``[]``.

    Each object's first remaining action starts where the plan predicted the object to
    be.  If the object is within the execution tolerance of that pose (the drift is
    execution or perception noise), the action now starts from where the object is;
    then the whole rest must be valid and reach the goal.  An object further off, or a
    rest that no longer works, means planning again.
    """
    if not pending:
        return []
    tol_m, tol_rad = _tolerance(cfg)
    index = {oid: i for i, oid in enumerate(here.ids)}
    state = here.start_state
    rebased: list[Action] = []
    seen: set[str] = set()
    for a in pending:
        if a.object_id not in seen:
            seen.add(a.object_id)
            here_pose = state[index[a.object_id]]
            d, turn = pose_distance(a.path[0], here_pose)
            if d > tol_m or turn > tol_rad:
                log.info("re-planning: %s is %.1f mm / %.1f deg from where the plan expects it",
                         a.object_id, d * 1e3, math.degrees(turn))
                return []
            path = np.array(a.path, dtype=float, copy=True)
            path[0, :2] = here_pose[:2]
            path[0, 2] = path[0, 2] + float(angle_diff(path[0, 2], here_pose[2]))
            a = Action(a.object_id, a.primitive, path, a.cost, a.extra)
        rebased.append(a)
    verdict = check_plan(here, Plan(here.name, "kept", True, rebased))
    if verdict.valid and verdict.reached_goal:
        return rebased
    log.info("re-planning: the rest of the plan no longer fits the state (%s)",
             verdict.errors[0] if verdict.errors else "goal not reached")
    return []
