"""Post-processing of a finished plan: shorter push paths for execution."""
from __future__ import annotations

import time

import numpy as np

from remp_robot.model.plan import Action
from remp_robot.model.scene import Primitive, Scene
from remp_robot.planning.context import PlanningContext, draw_seed
from remp_robot.planning.costs import action_cost


def refine_pushes(ctx: PlanningContext, scene: Scene, actions: list[Action], seed: int,
                  deadline: float | None = None) -> list[Action]:
    """Re-plan each non-straight push of a finished plan with the optimising planner.

    The state before every action is replayed, and a refined path replaces the search
    path only when it is valid there and cheaper, so the plan stays valid.  No new
    optimisation starts after ``deadline`` (``time.monotonic()``); each one takes about
    ``execute_time_s + simplify_time_s``.
    """
    state = scene.start_state
    out = []
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    for a in actions:
        i = scene.index(a.object_id)
        if a.primitive is Primitive.PUSH and len(a.path) > 2 and (deadline is None or time.monotonic() < deadline):
            path = ctx.pushes.optimise(state, i, a.end, draw_seed(rng))
            if path is not None:
                cost = action_cost(a.primitive, path, ctx.cfg.costs)
                if cost < a.cost:
                    a = Action(a.object_id, a.primitive, path, cost)
        out.append(a)
        state = state.copy()
        state[i] = a.end
    return out
