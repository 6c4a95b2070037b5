"""PMMR as a planner: receding horizon or plan-once, writing ``remp-plan/1``.

* ``receding``: search ``budget`` seconds (PMMR-X, early stops aside), commit the best
  root child (top-k mean), re-root the tree on it (subtree kept), repeat.  When a found
  solution already has the action lower bound's length it is committed whole: no
  further search could shorten it; so it is after ``pmmr.commit_when_stale`` decisions
  in a row that did not shorten it (the later decisions seldom do, and each costs a
  whole budget).
* ``once``: search until a solution is found (then ``solution_visits`` more root
  visits, or the lower bound), and return the whole sequence from that one search — as
  the paper's real-robot runs planned everything up front.  If a budget passes without
  any solution, the best root child is committed and the search goes on from there.

Both stop after ``max_actions`` actions (unsolved) or at the run's time limit.

The tree starts from known solutions (beyond the paper; ``--no-warm-start`` leaves
them out): a park-then-order plan (:mod:`remp_robot.planning.ordered`,
``pmmr.ordered_start``) and, unless that one already has the lower bound's length, the
plan HBFS gives (``pmmr.warm_start``).
"""
from __future__ import annotations

import logging
import time
from dataclasses import replace

import numpy as np

from remp_robot.config import Config
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import Scene
from remp_robot.planning.api import Mode, PlanOptions, RunSettings, register, run_settings
from remp_robot.planning.clock import Budget, wall_end
from remp_robot.planning.context import PlanningContext
from remp_robot.planning.parallel import JobPool, decide_all
from remp_robot.planning.pmmr.search import Search
from remp_robot.planning.refine import merge_finished, refine_pushes

log = logging.getLogger(__name__)


def run_pmmr(scene: Scene, cfg: Config, opts: PlanOptions) -> Plan:
    t0 = time.monotonic()
    run = run_settings(opts, cfg)
    budget, max_actions, workers = run.budget_s, run.max_actions, run.workers
    hard = t0 + run.time_limit_s
    rng = np.random.default_rng(np.random.SeedSequence([run.seed, 0x504D4D52]))
    actions: list[Action] = []
    status = "max_actions"
    decisions = []
    with JobPool(scene, cfg, workers) as pool:  # one pool: the warm start's HBFS uses it too
        ctx = pool.ctx or PlanningContext(scene, cfg)
        search = Search(ctx, pool, rng, scene.start_state)
        search.max_solution = max_actions
        ordered = _ordered_start(ctx, scene, cfg, run, hard, search.lower_bound)
        if ordered is not None:
            search.inject(ordered)
        warm = None
        if ordered is None or not search.proved_shortest(len(ordered)):  # at a bound: no HBFS
            warm = _warm_start(scene, cfg, run, pool, hard)
        if warm is not None:
            search.inject(warm.actions)
        known = None if search.best is None else len(search.best.actions)  # the best solution's length so far
        if known is not None:
            run.found(known)
        stale = 0  # decisions in a row that did not shorten it
        while not search.root.terminal:
            if len(actions) >= max_actions:
                break
            if time.monotonic() >= hard:
                status = "time_limit"
                break
            search.max_solution = max_actions - len(actions)
            stats = search.run(budget, hard)
            best = search.best
            now = None if best is None else len(actions) + len(best.actions)
            stale = stale + 1 if now is not None and known is not None and now >= known else 0
            if now is not None:
                run.found(now)
            known = now
            decisions.append({"simulations": stats.simulations, "stop": stats.stop,
                              "root_visits": search.root.visits, "best_actions": now})
            if best is not None and (run.mode is Mode.ONCE or search.proved_shortest(len(best.actions))
                                     or 0 < cfg.pmmr.commit_when_stale <= stale):
                actions.extend(best.actions)
                break
            # With a complete solution in hand, follow it (searching on only improves it);
            # without one, commit the root child with the best top-k mean.
            child = search.solution_child() if best is not None else search.best_child()
            if child is None:  # the search made no child in time: one HBFS decision instead
                child = _fallback_child(search, pool, run, hard, len(actions))
            if child is None:
                status = "time_limit" if time.monotonic() >= hard else "no_action"
                log.info("pmmr: no valid action from the current state")
                break
            actions.append(child.action)
            search.commit(child)
        state = scene.start_state
        for a in actions:
            state[scene.index(a.object_id)] = a.end
        solved = bool(ctx.model.at_goal_mask(state).all()) and len(actions) <= max_actions
        found = len(actions)
        if solved:
            status = "solved"
            if len(actions) > search.lower_bound:  # at the bound no move can be needless
                actions = merge_finished(ctx, scene, actions, run.seed, hard)
            actions = refine_pushes(ctx, scene, actions, run.seed, deadline=hard, pool=pool)
        robot_time = ctx.robot_time.plan_time(actions)
    return Plan(
        scene=scene.name, planner="pmmr", solved=solved, actions=actions,
        plan_time_s=time.monotonic() - t0, robot_time_s=robot_time,
        extra={"status": status, "seed": run.seed, "workers": workers, "mode": run.mode.value,
               "budget_s": budget, "clock": cfg.planning.clock, "decisions": decisions,
               "warm_start_actions": None if warm is None else warm.n_actions,
               "ordered_actions": None if ordered is None else len(ordered),
               "merged_actions": found - len(actions)},
    )


def _fallback_child(search: Search, pool: JobPool, run: RunSettings, hard: float, step: int):
    """A root child made from one parallel HBFS decision, or ``None``."""
    from remp_robot.planning.hbfs import decide

    budget = Budget.of(search.ctx.cfg.planning.clock, run.budget_s, wall_end(hard))
    seeds = np.random.SeedSequence([run.seed, 0xFA11, step]).spawn(pool.workers)
    answers = decide_all(pool, decide, search.root.state, seeds, budget)
    ranked = sorted((c for ans in answers for c in ans), key=lambda c: c.key)
    if not ranked:
        return None
    log.info("pmmr: no searched move at step %d; taking HBFS's (tier %g)", step, ranked[0].tier)
    return search.add_child(ranked[0].action)


def _ordered_start(ctx: PlanningContext, scene: Scene, cfg: Config, run: RunSettings, hard: float,
                   lower_bound: int) -> list[Action] | None:
    """A park-then-order plan (``pmmr.ordered_start``, :mod:`remp_robot.planning.ordered`)
    within ``pmmr.ordered_time_s`` of the planner's clock, its needless moves merged, or
    ``None``."""
    if not cfg.pmmr.ordered_start or len(scene.objects) == 0:
        return None
    from remp_robot.planning.ordered import ordered_plan

    rng = np.random.default_rng(np.random.SeedSequence([run.seed, 0x4F524452]))
    actions = ordered_plan(ctx, scene, rng, Budget.of(cfg.planning.clock, cfg.pmmr.ordered_time_s, wall_end(hard)))
    if actions is None or len(actions) > run.max_actions:
        log.info("pmmr: no park-then-order plan")
        return None
    if len(actions) > lower_bound:
        actions = merge_finished(ctx, scene, actions, run.seed, hard)
    log.info("pmmr: park-then-order plan with %d actions", len(actions))
    return actions


def _warm_start(scene: Scene, cfg: Config, run: RunSettings, pool: JobPool, hard: float) -> Plan | None:
    """An HBFS solution to start the tree from (``pmmr.warm_start``), or ``None``.

    HBFS's own retries (:func:`~remp_robot.planning.hbfs.run_hbfs_attempts`) with
    ``pmmr.warm_start_attempts`` and ``warm_start_time_s``; unset (the default), an HBFS
    plan's (``hbfs.retry_*``): the tree starts from the plan ``plan --planner hbfs`` gives."""
    if cfg.pmmr.warm_start != "hbfs":
        return None
    from remp_robot.planning.hbfs import run_hbfs_attempts

    wall_left = hard - time.monotonic()
    if wall_left <= 0:
        return None
    plan = run_hbfs_attempts(scene, cfg, replace(run, time_limit_s=wall_left), pool, cfg.pmmr.warm_start_attempts,
                             cfg.pmmr.warm_start_time_s, refine=False)
    log.info("pmmr: warm start from hbfs (%d attempts): %s, %d actions", plan.extra["attempt"] + 1,
             "solved" if plan.solved else "unsolved", plan.n_actions)
    return plan if plan.solved else None


@register("pmmr")
def _plan_pmmr(scene: Scene, cfg: Config, opts: PlanOptions) -> Plan:
    return run_pmmr(scene, cfg, opts)
