"""Post-processing of a finished plan: needless moves merged away, shorter push paths."""
from __future__ import annotations

import time
from concurrent.futures import Future

import numpy as np

from remp_robot.model.plan import Action
from remp_robot.model.pose import angle_diff
from remp_robot.model.scene import Primitive, Scene
from remp_robot.planning.context import PlanningContext, draw_seed
from remp_robot.planning.costs import action_cost
from remp_robot.planning.parallel import JobPool

MERGE_TIME_S = 30.0  # wall bound on merging a finished plan's needless moves (it takes < 1 s)
MAX_WINDOW = 6  # the longest run of actions re-sequenced as one
RESEQUENCE_PUSH_QUERIES = 30  # push-path searches a re-sequencing pass may make
RESEQUENCE_PUSH_S = 0.1  # the bound of each
REFINE_SLACK = 3.0  # refinements side by side: their wall bound, in their expected time, on a loaded machine


def refine_pushes(ctx: PlanningContext, scene: Scene, actions: list[Action], seed: int,
                  deadline: float | None = None, pool: JobPool | None = None) -> list[Action]:
    """Re-plan each non-straight push of a finished plan with the optimising planner.

    A refined path replaces the search path only when it is valid in the state before
    its action and cheaper, so the plan stays valid.  A refinement keeps the action's
    end, so every action's state is known from the plan up front: with ``pool`` the
    pushes are refined side by side on its workers, each with the seed it has one after
    another.  No refinement starts after ``deadline`` (``time.monotonic()``);
    each takes about ``execute_time_s + simplify_time_s`` of the planner's clock.
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    states = _states(scene, actions, None)
    jobs: dict[int, Future] = {}
    for k, a in enumerate(actions):
        if a.primitive is Primitive.PUSH and len(a.path) > 2 and (deadline is None or time.monotonic() < deadline):
            args = (states[k], scene.index(a.object_id), a.end, draw_seed(rng))
            jobs[k] = pool.submit(_optimise, *args) if pool is not None else _done(_optimise(ctx, *args))
    if pool is not None and jobs:
        per_job = ctx.cfg.push_path.execute_time_s + ctx.cfg.push_path.simplify_time_s
        bound = time.monotonic() + per_job * (len(jobs) / pool.workers + 1) * REFINE_SLACK + 1.0
        while (waiting := [f for f in jobs.values() if not f.done()]) and time.monotonic() < bound:
            pool.wait(waiting, bound - time.monotonic())
    out = []
    for k, a in enumerate(actions):
        fut = jobs.get(k)
        path = fut.result() if fut is not None and fut.done() and fut.exception() is None else None
        if fut is not None and not fut.done() and pool is not None:
            pool.cancel(fut)  # past its bound: the search path stays
        if path is not None:
            cost = action_cost(a.primitive, path, ctx.cfg.costs)
            if cost < a.cost:
                a = Action(a.object_id, a.primitive, path, cost)
        out.append(a)
    return out


def _optimise(ctx: PlanningContext, state: np.ndarray, i: int, end: np.ndarray, seed: int) -> np.ndarray | None:
    return ctx.pushes.optimise(state, i, end, seed)


def _done(value) -> Future:
    fut: Future = Future()
    fut.set_result(value)
    return fut


def merge_finished(ctx: PlanningContext, scene: Scene, actions: list[Action], seed: int,
                   hard: float) -> list[Action]:
    """A planner's solved plan through :func:`drop_needless_moves` when
    ``planning.merge_moves`` is on, within ``MERGE_TIME_S`` and the run's deadline ``hard``
    (``time.monotonic()``)."""
    if not ctx.cfg.planning.merge_moves:
        return actions
    return drop_needless_moves(ctx, scene, actions, seed, deadline=min(hard, time.monotonic() + MERGE_TIME_S))


def _states(scene: Scene, actions: list[Action], start: np.ndarray | None) -> list[np.ndarray]:
    """``states[k]``: the state before action ``k`` (``states[-1]``: after the last)."""
    state = scene.start_state if start is None else np.array(start, dtype=float)
    out = [state]
    for a in actions:
        state = state.copy()
        state[scene.index(a.object_id)] = a.end
        out.append(state)
    return out


def _valid_with(ctx: PlanningContext, scene: Scene, a: Action, state: np.ndarray, i: int, pose: np.ndarray) -> bool:
    """Action ``a`` (not moving object ``i``) is valid from ``state`` with ``i`` at ``pose``."""
    state = state.copy()
    state[i] = pose
    j = scene.index(a.object_id)
    if a.primitive is Primitive.PUSH:
        return ctx.model.path_valid(state, j, a.path)
    return ctx.model.pose_valid(state, j, a.end)


def _same_pose(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.abs(a[:2] - b[:2]).max() < 1e-9 and abs(float(angle_diff(a[2], b[2]))) < 1e-9)


def drop_needless_moves(ctx: PlanningContext, scene: Scene, actions: list[Action], seed: int,
                        deadline: float | None = None, push_time_s: float = 0.3,
                        push_tries: int = 3, start: np.ndarray | None = None) -> list[Action]:
    """A solved plan with moves that hindsight shows were not needed merged away.

    Two consecutive moves of one object (``A -> B`` at step ``i``, ``B -> C`` at step
    ``j``) become one move ``A -> C`` made at some step in between: before it the object
    waits at ``A``, after it at ``C``.  The latest such step is tried first; a move back
    to where it came from drops both.  A merge is kept only when every action in between
    stays valid with the object where it now waits and the merged move is valid (a push
    gets a new path, at most ``push_tries`` queries a pair), so the plan stays valid
    and ends in the same state with one or two actions fewer.  Where no merge applies,
    a short window is done again with one move per object (:func:`_resequence`).
    Greedy, first change first, until none applies or ``deadline``
    (``time.monotonic()``) passes.  ``start``: the state the actions start from
    (default: the scene's start).
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    changed = True
    while changed and (deadline is None or time.monotonic() < deadline):
        changed = False
        states = _states(scene, actions, start)
        last: dict[str, int] = {}
        pairs = []
        for k, a in enumerate(actions):
            if a.object_id in last:
                pairs.append((last[a.object_id], k))
            last[a.object_id] = k
        for i, j in pairs:
            if deadline is not None and time.monotonic() >= deadline:
                break
            merged = _merge(ctx, scene, actions, states, i, j, rng, push_time_s, push_tries)
            if merged is not None:
                actions = merged
                changed = True
                break
        if not changed and (deadline is None or time.monotonic() < deadline):
            shorter = _resequence(ctx, scene, actions, states, rng, deadline, [RESEQUENCE_PUSH_QUERIES])
            if shorter is not None:
                actions = shorter
                changed = True
    return actions


def _resequence(ctx: PlanningContext, scene: Scene, actions: list[Action], states: list[np.ndarray],
                rng: np.random.Generator, deadline: float | None, queries: list[int]) -> list[Action] | None:
    """``actions`` with a window of up to ``MAX_WINDOW`` actions that moves some object
    twice replaced by fewer: each object the window moves (and does not bring back)
    moved once, directly to where the window leaves it, in an order found by a
    depth-first search; ``None`` if no window allows it.  ``queries``: how many push-path
    searches (``RESEQUENCE_PUSH_S`` each) are left to it, where no straight push does."""
    for w in range(3, MAX_WINDOW + 1):
        for i in range(0, len(actions) - w + 1):
            if deadline is not None and time.monotonic() >= deadline:
                return None
            ids = list(dict.fromkeys(a.object_id for a in actions[i:i + w]))
            if len(ids) >= w:
                continue
            s0, s1 = states[i], states[i + w]
            moved = [k for k in map(scene.index, ids) if not _same_pose(s0[k], s1[k])]
            seq = _direct_sequence(ctx, s0, s1, moved, rng, queries)
            if seq is not None:
                return actions[:i] + seq + actions[i + w:]
    return None


def _direct_sequence(ctx: PlanningContext, s0: np.ndarray, s1: np.ndarray, objs: list[int],
                     rng: np.random.Generator, queries: list[int]) -> list[Action] | None:
    """Valid direct moves of every object of ``objs`` from ``s0`` to its pose in ``s1``
    (the others staying as in ``s0``), in some order; ``None`` if no order works.  The
    state before a move depends only on which objects have moved, so each (object,
    moved set) is tried once."""
    memo: dict[tuple[int, frozenset], Action | None] = {}

    def move(o: int, done: frozenset) -> Action | None:
        if (o, done) not in memo:
            state = s0.copy()
            for d in done:
                state[d] = s1[d]
            memo[(o, done)] = direct_move(ctx, state, o, s1[o], rng, queries)
        return memo[(o, done)]

    def search(done: frozenset, seq: list[Action]) -> list[Action] | None:
        if len(seq) == len(objs):
            return seq
        for o in objs:
            if o not in done and (a := move(o, done)) is not None:
                found = search(done | {o}, seq + [a])
                if found is not None:
                    return found
        return None

    return search(frozenset(), [])


def direct_move(ctx: PlanningContext, state: np.ndarray, o: int, target: np.ndarray, rng: np.random.Generator,
                queries: list[int], push_time_s: float = RESEQUENCE_PUSH_S) -> Action | None:
    """The move of ``o`` to ``target`` from ``state``, or ``None``: a pick-and-place, a
    straight push, or (while ``queries`` last: one is used up) a push searched for
    ``push_time_s``."""
    if not ctx.model.pose_valid(state, o, target):
        return None
    if not ctx.pushed[o]:
        return ctx.make_action(state, o, target, 0, 0.0)
    if ctx.pushes.straight_valid(state, o, state[o], target):
        return ctx.straight_push(state, o, target)
    if queries[0] <= 0:
        return None
    queries[0] -= 1
    return ctx.make_action(state, o, target, draw_seed(rng), push_time_s)


def _merge(ctx: PlanningContext, scene: Scene, actions: list[Action], states: list[np.ndarray], i: int, j: int,
           rng: np.random.Generator, push_time_s: float, push_tries: int) -> list[Action] | None:
    """``actions`` with moves ``i`` and ``j`` of one object merged (see
    :func:`drop_needless_moves`), or ``None`` where no merge is valid."""
    o = scene.index(actions[i].object_id)
    start, end = actions[i].path[0], actions[j].end
    queries = [push_tries]
    # the first action in between that needs the object away from its old pose (j: none)
    last = next((k for k in range(i + 1, j) if not _valid_with(ctx, scene, actions[k], states[k], o, start)), j)
    if _same_pose(start, end):
        return actions[:i] + actions[i + 1:j] + actions[j + 1:] if last == j else None
    for t in range(j, i, -1):  # the merged move goes just before original action t
        if t < j and not _valid_with(ctx, scene, actions[t], states[t], o, end):
            return None  # action t needs the object away from where it ends: no earlier step either
        if t > last:
            continue  # the object cannot wait at its old pose up to action t
        before = states[t].copy()
        before[o] = start
        move = direct_move(ctx, before, o, end, rng, queries, push_time_s)
        if move is not None:
            return actions[:i] + actions[i + 1:t] + [move] + actions[t:j] + actions[j + 1:]
    return None
