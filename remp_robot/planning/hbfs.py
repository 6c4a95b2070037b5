"""Hierarchical best-first search (HBFS, Algorithm 1 of the paper), parallel, receding.

One decision runs three tiers and returns the cheapest action of the first tier that
has any:

1. move an object straight to its goal (pick-n-place when the goal is free; push when
   a collision-free push path exists);
2. for every object whose goal is occupied, move each occupant *toward its own goal*
   (translation and rotation in step, so a pure rotation or translation works too —
   the authors' code skipped this tier whenever Δθ = 0), else to a sampled pose, in
   both cases to a pose that frees the goal.  For a push object whose goal is free but
   unreachable, the objects on its corridor count as occupants.  When no step toward
   the goal is free the blocker goes to a sampled pose, and when none of those gives an
   action, to a buffer pose in the largest free regions of the table
   (:mod:`remp_robot.planning.buffers`), clear of the corridor and, where possible, of
   the other unfinished objects' goals;
3. a random valid action.

Beyond the paper: tier-2 candidates are ranked by action cost plus a penalty for each
goal footprint of an unfinished object they would cover (so displaced objects are not
parked on someone else's goal), and the receding loop never returns to a state it has
already visited (so greedy choices cannot oscillate).

A push object whose goal is free but unreachable keeps its straight corridor clear:
tier-1 moves onto it wait (they are taken only when tier 2 has nothing).  ``plan``
retries an unsolved run with new seeds (:func:`run_hbfs_retrying`), and every second
attempt also keeps clear the corridors of push objects whose goal is taken for the
moment (``hold_waiting``).

Several searches run in parallel in worker processes, each with its own seed drawn
from the run's seed (never a shared seed), and the cheapest answer is taken; the
chosen action is applied and the search repeats from the new state, up to
``max_actions``.  ``--workers 1`` runs in-process and is reproducible for a seed.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace

import numpy as np
import shapely

from remp_robot.config import Config
from remp_robot.model.plan import Action, Plan
from remp_robot.model.scene import Scene
from remp_robot.planning.api import PlanOptions, RunSettings, register, run_settings
from remp_robot.planning.clock import Budget, RunMeter, Timer, wall_end
from remp_robot.planning.context import PlanningContext, draw_seed
from remp_robot.planning.costs import straight_move_costs
from remp_robot.planning.lower_bound import dependency_graph
from remp_robot.planning.refine import merge_finished, refine_pushes
from remp_robot.planning.parallel import JobPool, decide_all

log = logging.getLogger(__name__)

GOAL_OVERLAP_PENALTY = 0.5  # cost units per covered goal footprint (tier 2 ranking)
AT_GOAL_PENALTY = 1.0  # moving an object off its goal costs it a second action later
TRAP_PENALTY = 3.0  # a parked push object that could not get back to its goal
MAX_TRAP_CHECKS = 3  # way-back checks per blocker and decision
TRAP_CHECK_S = 0.2
FAR_AWAY = 1e3  # where ignored objects are put when planning a corridor (never in reach)
RETRY_SALT = 0x48424653
HELD_TIER = 2.5  # a tier-1 move held back (it would block a stuck push), taken when tier 2 has none
MAX_PUSH_TRIES = 6  # push-path calls per blocker before giving up on it (unreachable ones are cheap)


@dataclass(frozen=True)
class Candidate:
    """A ranked action: lower ``(tier, score)`` is better; ``score`` = cost + penalties."""

    tier: float  # 1, 2, HELD_TIER or 3
    score: float
    action: Action

    @property
    def key(self) -> tuple[float, float]:
        return (self.tier, self.score)


def decide(ctx: PlanningContext, state: np.ndarray, rng: np.random.Generator, budget: Budget,
           keep: int = 6, random_only: bool = False, hold_waiting: bool = False) -> list[Candidate]:
    """One HBFS decision within ``budget`` (in the planner's clock, started here): the
    best few candidates of the first tier that has any.

    ``random_only`` skips to tier 3 and returns up to ``keep`` random actions (used when
    every better candidate leads back to a visited state).  ``hold_waiting``: the
    corridors tier 1 keeps clear include those of push objects whose goal another
    object stands on for the moment (not only of those whose free goal is unreachable)."""
    clock = budget.start()
    model = ctx.model
    polys = model.polygons(state)
    at_goal = model.at_goal_mask(state)
    todo = [int(i) for i in rng.permutation(np.nonzero(~at_goal)[0])]
    search_t = ctx.cfg.push_path.search_time_s

    if random_only:
        return _random_actions(ctx, state, polys, rng, clock, keep)

    # Tier 1: straight to goal.
    tier1: list[Candidate] = []
    # Swept straight corridors of the unfinished pushes that cannot reach their goal now:
    # the goal is free but unreachable (or, with hold_waiting, another object stands on it).
    stuck_corridors = []
    for i in todo:
        goal = model.nearest_goal(i, state[i])  # the symmetric equivalent needing least turn
        if not model.valid_poses(state, i, goal[None], polys=polys)[0]:
            if hold_waiting and ctx.pushed[i]:
                stuck_corridors.append(_swept(ctx, i, np.array([state[i], goal])))
            continue
        if clock.left() <= 0:
            break
        full_search = clock.left() >= search_t  # a failure with less time proves little
        a = ctx.make_action(state, i, goal, draw_seed(rng), clock.push_time(search_t))
        if a is not None:
            tier1.append(Candidate(1, a.cost, a))
        elif ctx.pushed[i] and full_search:
            stuck_corridors.append(_swept(ctx, i, np.array([state[i], goal])))
    held: list[Candidate] = []  # tier-1 moves onto a stuck push's way: a last resort before tier 3
    if tier1 and stuck_corridors:
        # Do not put an object back on the way of a push that is waiting for it to clear.
        way = shapely.union_all(stuck_corridors)
        on_way = [bool(shapely.intersects(way, ctx.goal_polys[ctx.scene.index(c.action.object_id)])) for c in tier1]
        held = [c for c, w in zip(tier1, on_way) if w]
        tier1 = [c for c, w in zip(tier1, on_way) if not w]
    if tier1:
        return sorted(tier1, key=lambda c: c.key)[:keep]

    # Tier 2: free the goals (or push corridors) of unfinished objects.
    hbfs = ctx.cfg.hbfs
    tier2: list[Candidate] = []
    for i in todo:
        if clock.left() <= 0:
            break
        goal = model.nearest_goal(i, state[i])
        blockers = model.goal_blockers(state, i)
        region = ctx.goal_polys[i]
        if not blockers and ctx.pushed[i]:
            path = _corridor(ctx, state, i, goal, at_goal, rng, clock)
            blockers = sorted(j for j in model.path_conflicts(state, i, path) if j >= 0)
            region = _swept(ctx, i, path)
        unfinished = [k for k in todo if k != i]
        log.debug("hbfs tier 2: %s blocked by %s", ctx.scene.ids[i], [ctx.scene.ids[j] for j in blockers])
        for j in blockers:
            extra = AT_GOAL_PENALTY if at_goal[j] else 0.0
            tier2.extend(_displace(ctx, state, polys, i, j, region, unfinished, rng, clock, hbfs, extra))
    if tier2:
        return sorted(tier2, key=lambda c: c.key)[:keep]
    if held:
        return sorted((Candidate(HELD_TIER, c.score, c.action) for c in held), key=lambda c: c.key)[:keep]

    # Tier 3: a random valid action.
    return _random_actions(ctx, state, polys, rng, clock, 1)


def _random_actions(ctx: PlanningContext, state, polys, rng: np.random.Generator, clock: Timer,
                    count: int) -> list[Candidate]:
    """Up to ``count`` random valid actions, each on a different random object."""
    out: list[Candidate] = []
    search_t = ctx.cfg.push_path.search_time_s
    # Unfinished objects first (random order), then the ones already at goal.
    at_goal = ctx.model.at_goal_mask(state)
    order = [int(j) for j in rng.permutation(ctx.n)]
    order = [j for j in order if not at_goal[j]] + [j for j in order if at_goal[j]]
    for j in order:
        if clock.left() <= 0 or len(out) >= count:
            break
        poses = ctx.sampler.candidates(state, j, rng, polys=polys)
        poses = poses[rng.permutation(len(poses))][: ctx.cfg.hbfs.random_samples]
        for p in poses[:MAX_PUSH_TRIES] if ctx.pushed[j] else poses[:1]:
            a = ctx.make_action(state, j, p, draw_seed(rng), clock.push_time(search_t))
            if a is not None:
                out.append(Candidate(3, a.cost, a))
                break
    return out


def _swept(ctx: PlanningContext, i: int, path: np.ndarray):
    """The area object ``i``'s footprint sweeps along ``path``."""
    return ctx.swept(i, path)


def _corridor(ctx: PlanningContext, state, i: int, goal, at_goal, rng, clock: Timer) -> np.ndarray:
    """The way a push object ``i`` would take to its free goal if others made room.

    A push path that avoids only the objects already at their goals (the others are
    taken off the table for this query); the straight segment when there is none.
    Objects it crosses are the ones to move.
    """
    ghost = state.copy()
    movable = [j for j in range(ctx.n) if j != i and not at_goal[j]]
    ghost[movable, 0] = FAR_AWAY
    res = ctx.pushes.plan(ghost, i, goal, clock.push_time(ctx.cfg.push_path.search_time_s), draw_seed(rng))
    return res.path if res.ok else np.array([state[i], goal])


def _displace(ctx: PlanningContext, state, polys, i: int, j: int, region, unfinished: list[int],
              rng: np.random.Generator, clock: Timer, hbfs, extra: float = 0.0) -> list[Candidate]:
    """Tier-2 candidates moving blocker ``j`` off ``region`` (``i``'s goal or corridor).

    Steps toward ``j``'s goal first, else sampled poses; when none of them gives an
    action (no free spot near, or none reachable by a push), buffer poses in the largest
    free regions of the table, clear of the region and where possible of the others'
    goals."""
    others_goals = [k for k in unfinished if k != j]
    poses = ctx.sampler.toward(state, j, hbfs.blocker_step_m, hbfs.blocker_step_rad, polys=polys)
    poses = poses[ctx.region_clear(region, j, poses)]
    if len(poses) == 0:
        sampled = ctx.sampler.candidates(state, j, rng, polys=polys, include_goal=False)
        sampled = sampled[: hbfs.blocker_samples + 64]
        poses = sampled[ctx.region_clear(region, j, sampled)][: hbfs.blocker_samples]
    out = _try_poses(ctx, state, polys, i, j, poses, others_goals, rng, clock, extra)
    if not out and hbfs.buffer_poses > 0 and clock.left() > 0:
        buffers = ctx.free.buffer_poses(state, j, avoid=[region], goals_to_keep=list(ctx.goal_polys[others_goals]),
                                        count=hbfs.buffer_poses, polys=polys)
        out = _try_poses(ctx, state, polys, i, j, buffers, others_goals, rng, clock, extra)
    if not out:
        log.debug("hbfs tier 2: no pose for %s clears the way of %s", ctx.scene.ids[j], ctx.scene.ids[i])
    return out


def _try_poses(ctx: PlanningContext, state, polys, i: int, j: int, poses: np.ndarray, others_goals: list[int],
               rng: np.random.Generator, clock: Timer, extra: float) -> list[Candidate]:
    """The best action moving ``j`` to one of ``poses`` (cost + goal-overlap penalty)."""
    if len(poses) == 0:
        return []
    est = straight_move_costs(ctx.primitive(j), state[j], poses, ctx.cfg.costs)
    score = est + GOAL_OVERLAP_PENALTY * ctx.goal_overlaps(j, poses, others_goals)
    order = np.argsort(score, kind="stable")
    if ctx.pushed[j]:
        # Straight pushes need no OMPL call: take the best candidate reachable in a
        # straight line if there is one, and spend push-path calls on the best few else.
        ok = ctx.pushes.straight_valid_many(state, j, state[j], poses[order[:16]], polys)
        straight = [k for k, good in zip(order[:16], ok) if good]
        order = straight[:1] + [k for k in order if k not in straight[:1]][: MAX_PUSH_TRIES - 1]
    out: list[Candidate] = []
    for k in order:
        if clock.left() <= 0:
            break
        a = ctx.make_action(state, j, poses[k], draw_seed(rng), clock.push_time(ctx.cfg.push_path.search_time_s))
        if a is None:
            continue
        # A pushed blocker parked where it cannot get back to its goal once i is at its
        # own (a dead end behind i's goal) is kept only as a last resort.
        trapped = bool(ctx.pushed[j]) and len(out) < MAX_TRAP_CHECKS and _trapped(ctx, state, i, j, a.end, draw_seed(rng))
        out.append(Candidate(2, float(score[k] - est[k] + a.cost + extra + TRAP_PENALTY * trapped), a))
        if not trapped:
            break
    return out


def _trapped(ctx: PlanningContext, state, i: int, j: int, pose: np.ndarray, seed: int) -> bool:
    """Whether push object ``j`` parked at ``pose`` finds no way back to its goal once ``i``
    is at its goal (a push-path query of ``TRAP_CHECK_S``: a heuristic for ranking)."""
    after = state.copy()
    after[j] = pose
    after[i] = ctx.model.nearest_goal(i, state[i])
    goal = ctx.model.nearest_goal(j, pose)
    if not ctx.model.valid_poses(after, j, goal[None])[0] or ctx.model.conflicts(after, j, pose[None])[0].any():
        return False  # j's goal is taken, or not a state that follows: nothing to conclude
    return not ctx.pushes.plan(after, j, goal, TRAP_CHECK_S, seed).ok


def _state_key(state: np.ndarray) -> tuple:
    """A coarse signature of a state (1 mm, ~0.6°) for loop avoidance."""
    turn = np.round(np.remainder(state[:, 2], 2 * math.pi) * 100) % round(200 * math.pi)
    q = np.column_stack([np.round(state[:, :2] * 1000), turn])
    return tuple(q.astype(np.int64).ravel().tolist())


def run_hbfs(scene: Scene, cfg: Config, opts: PlanOptions, refine: bool = True,
             pool: JobPool | None = None, limit_s: float | None = None, meter: RunMeter | None = None,
             hold_waiting: bool = False) -> Plan:
    """Plan ``scene`` with receding-horizon parallel HBFS (one attempt: one seed).

    ``refine``: re-plan the curved pushes of a solved plan for execution (off when the
    plan only seeds another planner).  ``pool``: workers to use (e.g. PMMR's, for its
    warm start); by default the run starts and ends its own.  ``limit_s``: a bound on
    the whole run in the planner's clock (PMMR's warm start), on top of the wall-clock
    ``time_limit_s``, read from ``meter`` (by default one started here).  ``hold_waiting``:
    see :func:`decide`."""
    t0 = time.monotonic()  # the workers' start counts as planning time
    run = run_settings(opts, cfg)
    if pool is None:
        with JobPool(scene, cfg, run.workers) as own:
            return _run_hbfs(scene, cfg, run, refine, own, t0, limit_s, meter, hold_waiting)
    return _run_hbfs(scene, cfg, run, refine, pool, t0, limit_s, meter, hold_waiting)


def _run_hbfs(scene: Scene, cfg: Config, run: RunSettings, refine: bool, pool: JobPool, t0: float,
              limit_s: float | None, meter: RunMeter | None, hold_waiting: bool = False,
              width: int | None = None) -> Plan:
    """One HBFS attempt; ``width``: parallel decisions a step ranks together (default:
    one per worker)."""
    hard = t0 + run.time_limit_s
    hard_wall = wall_end(hard)
    meter = meter or RunMeter(cfg.planning.clock, pool.workers)
    ctx = pool.ctx or PlanningContext(scene, cfg)
    state = scene.start_state
    actions: list[Action] = []
    visited = {_state_key(state)}
    status = "max_actions"
    root_seq = np.random.SeedSequence(run.seed)
    workers = pool.workers
    for step in range(run.max_actions):
        if ctx.model.at_goal_mask(state).all():
            break
        if step + dependency_graph(scene, state).lower_bound > run.max_actions:
            # even the best continuation ends unsolved: stop early (a retry gets the time)
            status = "bound"
            break
        if time.monotonic() >= hard or (limit_s is not None and meter.elapsed() >= limit_s):
            status = "time_limit"
            break
        chosen = None
        for random_only in (False, True):
            # a fresh (bounded) budget for the fallback
            seconds = run.budget_s if limit_s is None else max(0.01, min(run.budget_s, limit_s - meter.elapsed()))
            budget = Budget.of(cfg.planning.clock, seconds, hard_wall)
            seeds = root_seq.spawn(1)[0].spawn(min(workers, width or workers))
            answers = decide_all(pool, decide, state, seeds, budget, meter, random_only=random_only,
                                 hold_waiting=hold_waiting)
            ranked = sorted((c for ans in answers for c in ans), key=lambda c: c.key)
            for c in ranked:
                nxt = state.copy()
                nxt[scene.index(c.action.object_id)] = c.action.end
                if _state_key(nxt) not in visited:
                    chosen, state = c, nxt
                    break
            if chosen is not None:
                break
        if chosen is None:
            status = "time_limit" if time.monotonic() >= hard else "stuck"
            log.info("hbfs: no new action at step %d", step)
            break
        visited.add(_state_key(state))
        actions.append(chosen.action)
        log.debug("hbfs step %d: tier %g %s %s", step, chosen.tier, chosen.action.object_id,
                  chosen.action.primitive.value)
    solved = bool(ctx.model.at_goal_mask(state).all())
    found = len(actions)
    if solved:
        status = "solved"
        actions = merge_finished(ctx, scene, actions, run.seed, hard)
    if solved and refine:
        actions = refine_pushes(ctx, scene, actions, run.seed, deadline=hard, pool=pool)
    return Plan(
        scene=scene.name, planner="hbfs", solved=solved, actions=actions,
        plan_time_s=time.monotonic() - t0,
        robot_time_s=ctx.robot_time.plan_time(actions),
        extra={"status": status, "seed": run.seed, "workers": workers, "clock": cfg.planning.clock,
               "merged_actions": found - len(actions)},
    )


def attempt_width(attempt: int) -> int | None:
    """Parallel decisions a step of retry ``attempt`` ranks together: every worker's
    (``None``) for attempts 0, 2, 3, 6, 7, ..., one for 1, 4, 5, 8, 9, ...

    The best of several workers' candidates is the greedier choice, and greed is what
    fails on the hard cases: HBFS with 2 workers solved r.6.1 seed 7 in 1 of 18 attempts,
    with 1 worker in its second.  With one worker every attempt is as before."""
    return 1 if attempt > 0 and attempt % 4 in (0, 1) else None


def alternate_hold(attempt: int) -> bool:
    """``hold_waiting`` for retry ``attempt`` (0 = the first): off, on, off, ...

    The two policies fail on different cases (holding the moves onto a waiting push's
    corridor solves r.6.1 for more seeds and r.7.3 for fewer), so retries alternate
    them; the first attempt holds only the moves onto the corridor of a push whose free
    goal is unreachable (and, since the held tier, takes them before a random move)."""
    return attempt % 2 == 1


def run_hbfs_retrying(scene: Scene, cfg: Config, opts: PlanOptions) -> Plan:
    """HBFS as ``plan`` runs it: :func:`run_hbfs_attempts` on a pool of its own."""
    t0 = time.monotonic()
    run = run_settings(opts, cfg)
    with JobPool(scene, cfg, run.workers) as pool:
        plan = run_hbfs_attempts(scene, cfg, run, pool)
    plan.plan_time_s = time.monotonic() - t0
    return plan


def run_hbfs_attempts(scene: Scene, cfg: Config, run: RunSettings, pool: JobPool, attempts: int | None = None,
                      retry_time_s: float | None = None, refine: bool = True) -> Plan:
    """HBFS runs with new seeds until one solves: the first with the run's seed, then up
    to ``attempts`` (``None``: ``hbfs.retry_attempts``) in all while ``retry_time_s``
    (``None``: ``hbfs.retry_time_s``) of the planner's clock lasts (counted
    over all of them, so a case the first seed solves costs nothing more) and the
    run's wall-clock limit allows.

    HBFS is greedy: a seed that fails usually fails for good (it wanders to
    ``max_actions``) while another seed solves; the attempts alternate the tier-1
    policy (:func:`alternate_hold`) and the width of a step (:func:`attempt_width`)
    too.  The answer is the first solved plan (its needless moves merged);
    when none solves, the first attempt's plan.  Reproducible for a seed with one
    worker, as each attempt is; PMMR's warm start is this with its pool, so it starts
    from the plan HBFS itself would give."""
    attempts = cfg.hbfs.retry_attempts if attempts is None else attempts
    retry_time_s = cfg.hbfs.retry_time_s if retry_time_s is None else retry_time_s
    t0 = time.monotonic()
    seeds = np.random.SeedSequence([run.seed, RETRY_SALT]).generate_state(max(1, attempts))
    first: Plan | None = None
    meter = RunMeter(cfg.planning.clock, pool.workers)
    for k in range(max(1, attempts)):
        wall_left = run.time_limit_s - (time.monotonic() - t0)
        if k > 0 and (wall_left <= 0 or meter.elapsed() >= retry_time_s):
            break
        seed = run.seed if k == 0 else int(seeds[k])
        limit = None if k == 0 else retry_time_s  # read from the meter shared by the attempts
        attempt = replace(run, seed=seed, time_limit_s=wall_left)
        plan = _run_hbfs(scene, cfg, attempt, refine, pool, time.monotonic(), limit, meter, alternate_hold(k),
                         attempt_width(k))
        plan.extra["attempt"] = k
        if plan.solved:
            run.found(plan.n_actions)
        log.info("hbfs: attempt %d (seed %d): %s, %d actions", k, seed, "solved" if plan.solved else "unsolved",
                 plan.n_actions)
        if first is None or plan.solved:
            first = plan
        if plan.solved:
            break
    first.plan_time_s = time.monotonic() - t0
    first.extra["seed"] = run.seed
    return first


@register("hbfs")
def _plan_hbfs(scene: Scene, cfg: Config, opts: PlanOptions) -> Plan:
    # HBFS decides one action at a time, so offline both modes give the same plan.
    return run_hbfs_retrying(scene, cfg, opts)
