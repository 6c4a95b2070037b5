"""Refining a finished plan's curved pushes, one after another or side by side on workers."""
from __future__ import annotations

import numpy as np

from remp_robot.config import Config
from remp_robot.geometry.plan_check import check_plan
from remp_robot.model.plan import Plan
from remp_robot.model.scene import Primitive
from remp_robot.planning.context import PlanningContext
from remp_robot.planning.parallel import JobPool
from remp_robot.planning.refine import refine_pushes
from tests.conftest import make_scene, obj, rect


def _plan_around_walls():
    """Two boxes pushed around a wall each: two curved pushes, each with its own state."""
    scene = make_scene(
        obj("box1", rect(0.06, 0.06), [0.10, 0.12, 0.0], [0.62, 0.12, 0.0], "push"),
        obj("box2", rect(0.06, 0.06), [0.62, 0.40, 0.0], [0.10, 0.40, 0.0], "push"),
        obj("wall", rect(0.04, 0.30), [0.36, 0.26, 0.0], [0.36, 0.26, 0.0], "push"))
    cfg = Config()
    ctx = PlanningContext(scene, cfg)
    state, actions = scene.start_state, []
    for i in (0, 1):
        a = ctx.make_action(state, i, scene.objects[i].goal, seed=5 + i, time_s=3.0)
        assert a is not None and a.primitive is Primitive.PUSH and len(a.path) > 2  # around the wall
        actions.append(a)
        state = state.copy()
        state[i] = a.end
    return scene, cfg, ctx, actions


def test_refined_pushes_keep_their_ends_and_the_plan_valid_alone_and_on_workers():
    scene, cfg, ctx, actions = _plan_around_walls()
    alone = refine_pushes(ctx, scene, actions, seed=1)
    with JobPool(scene, cfg, 2) as pool:
        side_by_side = refine_pushes(ctx, scene, actions, seed=1, pool=pool)
        assert len(pool.pids) == 2  # a pool of worker processes, not in-process
    for refined in (alone, side_by_side):
        assert [a.object_id for a in refined] == [a.object_id for a in actions]
        for a, before in zip(refined, actions):
            assert np.allclose(a.end, before.end) and a.cost <= before.cost + 1e-12
        verdict = check_plan(scene, Plan(scene.name, "t", True, refined))
        assert verdict.valid and verdict.reached_goal, verdict.errors


def test_no_refinement_starts_after_the_deadline():
    import time

    scene, _, ctx, actions = _plan_around_walls()
    kept = refine_pushes(ctx, scene, actions, seed=1, deadline=time.monotonic() - 1.0)
    assert all(a is b for a, b in zip(kept, actions))
