"""Worker-side work of PMMR: make a child's action, then simulate from it.

Runs in a worker process (or in-process with one worker).  The child's action is made
here because a push needs an OMPL path (the expensive part); rollouts use the smaller
action space (the rollout sampling counts, straight pushes first, short OMPL bounds).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from remp_robot.model.plan import Action
from remp_robot.planning.clock import Budget, cpu_time
from remp_robot.planning.context import PlanningContext, draw_seed
from remp_robot.planning.pmmr.reward import (object_rewards, random_action_probability, returned_reward,
                                             state_reward)


@dataclass(frozen=True)
class SimJob:
    parent_state: np.ndarray
    object_index: int
    target: np.ndarray
    depth: int  # the child's depth below the root
    cost: float  # cumulative cost from the root to the parent
    base: float  # R_b
    max_depth: int
    rollout_len: int
    seed: int
    budget: Budget  # the rollout stops when it is spent (planner's clock, started in the worker)
    push_time_s: float  # bound of the child's push-path search


@dataclass(frozen=True)
class SimResult:
    action: Action | None  # None: the child could not be made (no push path)
    reward: float
    rollout: list[Action]
    solved: bool  # child state + rollout reach the goal
    cpu_s: float = 0.0  # CPU seconds the simulation took (in the process that ran it)


def _rollout_action(ctx: PlanningContext, state: np.ndarray, at_goal: np.ndarray, depth: int,
                    rng: np.random.Generator, polys) -> Action | None:
    """One step of the biased rollout policy."""
    model = ctx.model
    t_push = ctx.cfg.push_path.rollout_time_s
    search = ctx.cfg.pmmr.rollout_push_search

    def move(i: int, target: np.ndarray, straight: bool | None = None) -> Action | None:
        """``straight``: whether the straight push to ``target`` is known to be valid."""
        if ctx.pushed[i] and not search:
            if straight is None:
                straight = ctx.pushes.straight_valid(state, i, state[i], target, polys)
            if not straight:
                return None
            seed = draw_seed(rng)  # as make_action's path search would: the same stream either way
            if ctx.cfg.push_path.try_straight_first:  # what the path search would answer at once
                return ctx.straight_push(state, i, target)
            return ctx.make_action(state, i, target, seed, t_push)
        return ctx.make_action(state, i, target, draw_seed(rng), t_push)

    if rng.random() >= random_action_probability(depth):
        for i in (int(i) for i in rng.permutation(np.nonzero(~at_goal)[0])):
            goal = model.nearest_goal(i, state[i])
            if not model.valid_poses(state, i, goal[None], polys=polys)[0]:
                continue
            a = move(i, goal)
            if a is not None:
                return a
    for j in (int(j) for j in rng.permutation(ctx.n)):
        poses = ctx.sampler.candidates(state, j, rng, rollout=True, polys=polys)
        if len(poses) == 0:
            continue
        poses = poses[rng.permutation(len(poses))]
        if ctx.pushed[j]:
            # the first straight push among a few (one by one: the first is often valid,
            # and each is a dense check)
            straight = next((p for p in poses[:8] if ctx.pushes.straight_valid(state, j, state[j], p, polys)), None)
            a = move(j, poses[0], False) if straight is None else move(j, straight, True)
        else:
            a = ctx.make_action(state, j, poses[0], 0, 0.0)
        if a is not None:
            return a
    return None


def simulate(ctx: PlanningContext, job: SimJob) -> SimResult:
    """Make the child ``(object, target)`` of the parent state and roll out from it."""
    t0 = cpu_time()
    timer = job.budget.start()
    rng = np.random.default_rng(job.seed)
    cfg = ctx.cfg.pmmr
    i = job.object_index
    action = ctx.make_action(job.parent_state, i, job.target, draw_seed(rng), job.push_time_s)
    if action is None:
        return SimResult(None, 0.0, [], False, cpu_time() - t0)
    per_object = object_rewards(ctx.pushed, cfg)
    state = job.parent_state.copy()
    state[i] = action.end
    at_goal = ctx.model.at_goal_mask(state)
    cost = job.cost + action.cost
    depth = job.depth
    rewards = [state_reward(at_goal, per_object, cost, job.base, cfg)]
    rollout: list[Action] = []
    for _ in range(job.rollout_len):
        if at_goal.all() or depth >= job.max_depth or timer.expired():
            break
        polys = ctx.model.polygons(state)
        a = _rollout_action(ctx, state, at_goal, depth, rng, polys)
        if a is None:
            break
        k = ctx.scene.index(a.object_id)
        state = state.copy()
        state[k] = a.end
        at_goal = at_goal.copy()
        at_goal[k] = ctx.model.at_goal(k, a.end)
        cost += a.cost
        depth += 1
        rollout.append(a)
        rewards.append(state_reward(at_goal, per_object, cost, job.base, cfg))
    return SimResult(action, returned_reward(rewards, depth, cfg), rollout, bool(at_goal.all()),
                     cpu_time() - t0)
