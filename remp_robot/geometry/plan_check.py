"""The project's own validator of ``remp-plan/1`` plans (the rules of formats.md).

It applies exactly the format's tolerances (no planner margin): an object may only be
moved with a primitive its scene allows, a path starts where the object is (1 mm,
0.01 rad), a place pose and every pose of a push path (checked every 2 mm / 0.5°) are
inside the table and overlap nothing, and the plan reaches the goal when every object
covers its goal footprint with IoU >= 0.99.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.model.plan import Plan
from remp_robot.model.pose import angle_diff, path_length_xy
from remp_robot.model.scene import Primitive, Scene

POSE_TOL_M = 1e-3
POSE_TOL_RAD = 1e-2


@dataclass
class PlanVerdict:
    valid: bool
    reached_goal: bool
    errors: list[str] = field(default_factory=list)
    actions: int = 0
    push_actions: int = 0
    path_length_m: float = 0.0


def _push_hits(model: CollisionModel, state: np.ndarray, i: int, path: np.ndarray) -> set[int]:
    """What a push path hits (-1: the table edge), with bounded work for any input.

    A segment between two on-table waypoints is at most the table's diagonal plus twice
    the object's radius long, so interpolating it costs a bounded number of poses.  A
    waypoint off the table already breaks the rule; interpolating a segment towards it
    would cost poses in proportion to its distance (billions for a waypoint 1e6 m away).
    """
    on_table = model.inside(i, path)
    if on_table.all():
        return model.path_conflicts(state, i, path)
    hits = {-1}
    hits.update(np.nonzero(model.conflicts(state, i, path).any(axis=0))[0].tolist())
    for k in np.nonzero(on_table[:-1] & on_table[1:])[0]:
        hits |= model.path_conflicts(state, i, path[k:k + 2])
    return hits


def check_plan(scene: Scene, plan: Plan) -> PlanVerdict:
    model = CollisionModel(scene, Rules.formats())
    ids = scene.ids
    index = {oid: i for i, oid in enumerate(ids)}
    state = scene.start_state
    errors: list[str] = []
    pushes = 0
    length = 0.0

    def names(hits: set[int]) -> str:
        return ", ".join("the table edge" if j < 0 else repr(ids[j]) for j in sorted(hits))

    for k, a in enumerate(plan.actions):
        oid = a.object_id if a.object_id.isprintable() and a.object_id else repr(a.object_id)
        where = f"action {k} ({oid}, {a.primitive.value})"
        if a.object_id not in index:
            errors.append(f"{where}: unknown object")
            continue
        i = index[a.object_id]
        if scene.objects[i].primitive is Primitive.PUSH and a.primitive is not Primitive.PUSH:
            errors.append(f"{where}: object may only be pushed")
        path = np.asarray(a.path, dtype=float)
        cur = state[i]
        if (math.hypot(path[0, 0] - cur[0], path[0, 1] - cur[1]) > POSE_TOL_M
                or abs(float(angle_diff(cur[2], path[0, 2]))) > POSE_TOL_RAD):
            errors.append(f"{where}: path starts at {np.round(path[0], 4).tolist()}, "
                          f"object is at {np.round(cur, 4).tolist()}")
        length += path_length_xy(path)
        if a.primitive is Primitive.PICK_PLACE:
            hits = model.path_conflicts(state, i, path[-1:])  # the place pose alone
            if hits:
                errors.append(f"{where}: place pose hits {names(hits)}")
        else:
            pushes += 1
            hits = _push_hits(model, state, i, path)
            if hits:
                errors.append(f"{where}: push path hits {names(hits)}")
        state = state.copy()
        state[i] = path[-1]
    reached = bool(model.at_goal_mask(state).all())
    return PlanVerdict(not errors, reached, errors, len(plan.actions), pushes, length)
