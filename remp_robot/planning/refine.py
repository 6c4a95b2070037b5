"""Post-processing of a finished plan: shorter push paths for execution."""
from __future__ import annotations

import numpy as np

from remp_robot.model.plan import Action
from remp_robot.model.scene import Primitive, Scene
from remp_robot.planning.context import PlanningContext, draw_seed
from remp_robot.planning.costs import action_cost


def refine_pushes(ctx: PlanningContext, scene: Scene, actions: list[Action], seed: int) -> list[Action]:
    """Re-plan each non-straight push of a finished plan with the optimising planner.

    The state before every action is replayed, and a refined path replaces the search
    path only when it is valid there and shorter; so the plan stays valid.
    """
    state = scene.start_state
    out = []
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    for a in actions:
        i = scene.index(a.object_id)
        if a.primitive is Primitive.PUSH and len(a.path) > 2:
            res = ctx.pushes.plan(state, i, a.end, ctx.cfg.push_path.search_time_s, draw_seed(rng), refine=True)
            if res.ok:
                cost = action_cost(a.primitive, res.path, ctx.cfg.costs)
                if cost < a.cost:
                    a = Action(a.object_id, a.primitive, res.path, cost)
        out.append(a)
        state = state.copy()
        state[i] = a.end
    return out
