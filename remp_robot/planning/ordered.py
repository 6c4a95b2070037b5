"""Park-then-order plans: the action lower bound's own construction, tried for real.

The lower bound (:mod:`remp_robot.planning.lower_bound`) counts every object away from
its goal once and the objects of a feedback vertex set (FVS) of the dependency graph
once more.  A plan of exactly that length exists when parking places are free and
every move can go straight: park the FVS's objects where no goal is, then move each
object directly to its goal in an order the (now acyclic) graph allows.  Push objects
make it harder (a push needs a corridor, and an object at its start or goal may be in
it), which is where the greedy planners spend their extra actions.

:func:`ordered_plan` tries that construction for each candidate buffer set: the
minimum FVSs of the graph its moves face (the planner's clearance margin; sets with
fewer push objects first), then sets one or two larger, which may hold an object
already at its goal but in a push's straight corridor (it comes back after).  For a
set, a depth-first search over states (:class:`_Order`) moves an unfinished object
straight to its goal (pick-and-place, a straight push or a short push-path search), or
parks an object of the set that has not been parked yet, in one of the largest free
regions of that state (:class:`~remp_robot.planning.buffers.FreeSpace`), clear of the
unfinished objects' goals and of the corridors where it fits.  Parking when it is
needed and not up front leaves the most room.  A second pass, for the sets that would
give a shorter plan than the first pass's, parks at the planners' sampled target poses
too (:meth:`~remp_robot.planning.sampling.PoseSampler.candidates`; r.6.1 needs a parking
place no free-region centre offers).  The first set that works gives a plan of
(objects away from goal) + (set size) actions, plus one per parked object that started
at its goal: the bound itself when a minimum set works.  Every move is checked by the
planner's collision model as any planner's is; the search is bounded in the planner's
clock (``planning.clock``, so a seed's plan does not depend on the machine's load) and
by a number of push-path queries a set.

As PMMR's first seed it took PMMR on the paper's 40 cases (5 seeds) from 1.109 to
1.037 x the bound (150 of 200 runs at the bound) and its median plan time from 5.8 to
1.9 s (docs/benchmarks.md, "Issue 13, 2026-12-24").
"""
from __future__ import annotations

import logging

import numpy as np
import shapely

from remp_robot.model.plan import Action
from remp_robot.model.pose import straight_path
from remp_robot.model.scene import Scene
from remp_robot.planning.clock import Budget, Timer
from remp_robot.planning.context import PlanningContext
from remp_robot.planning.lower_bound import dependency_graph, feedback_sets
from remp_robot.planning.refine import direct_move

log = logging.getLogger(__name__)

EXTRA_PARKED = 2  # buffer sets up to this many objects larger than a minimum FVS
MAX_SETS = 40  # buffer sets tried
SETS_SCANNED = 400  # feedback sets enumerated before ranking (fewest push objects first)
PARK_BRANCHES = 2  # parking poses tried per object and state (the largest free regions)
PUSH_QUERIES = 32  # push-path searches per buffer set (unreachable targets cost none)
PUSH_S = 0.25  # the bound of each
SET_TIME_S = 6.0  # bound of one set's search (so one hopeless set cannot take it all)
FIRST_PASS_SHARE = 0.4  # of the budget, at most, for the first pass (free-region parking only)


def ordered_plan(ctx: PlanningContext, scene: Scene, rng: np.random.Generator,
                 budget: Budget) -> list[Action] | None:
    """A plan that parks a buffer set where needed and moves every object straight to
    its goal, or ``None`` if no set works within ``budget`` (the planner's clock, and
    each set within ``SET_TIME_S`` of it); see the module doc.  Shorter sets come first.
    A first pass parks in the largest free regions only, within ``FIRST_PASS_SHARE`` of
    the budget; unless its plan has the bound's length, a second pass tries the shorter
    sets with the planners' sampled target poses as parking places too."""
    timer = budget.start()
    graph = dependency_graph(scene, model=ctx.model)  # the planner's margin: the moves' own conflicts
    nodes = list(graph.nodes)
    if not nodes:
        return []
    start, goal = scene.start_state, scene.goal_state
    corridors = [ctx.swept(k, straight_path(start[k], goal[k])) for k in nodes if ctx.pushed[k]]
    blockers = _corridor_blockers(ctx, start, nodes, corridors)
    # a blocker has no edge: only sets larger than a minimum FVS hold one
    sets = feedback_sets(nodes + blockers, graph.edges, extra=EXTRA_PARKED, limit=SETS_SCANNED)

    def length(s: tuple[int, ...]) -> int:  # a parked blocker moves twice, as it starts at its goal
        return len(nodes) + len(s) + len(set(s) & set(blockers))

    sets = sorted(sets, key=lambda s: (length(s), sum(bool(ctx.pushed[k]) for k in s)))[:MAX_SETS]
    best: list[Action] | None = None
    # first pass: parking in the largest free regions only (the cheaper search); second,
    # for sets shorter than the first pass's plan, with sampled parking poses too
    for sampled, share in ((False, FIRST_PASS_SHARE), (True, 1.0)):
        pass_timer = Budget.of(budget.kind, share * timer.left(), budget.wall_end).start()
        for parked in sets:
            if (best is not None and length(parked) >= len(best)) or pass_timer.expired():
                break
            movers = nodes + [k for k in parked if k in blockers]
            bound = Budget.of(budget.kind, min(SET_TIME_S, pass_timer.left()), budget.wall_end)
            found = _Order(ctx, goal, movers, corridors, rng, bound.start(), sampled).search(start, frozenset(parked))
            if found is not None:
                log.info("ordered: %d actions (buffer set %s%s)", len(found), [scene.objects[k].id for k in parked],
                         ", sampled parking" if sampled else "")
                best = found
                break
        if best is not None:
            with timer.paused():  # the proof is not the construction's time
                if ctx.proved_shortest(start, len(best), graph.lower_bound):
                    break
    return best


class _Order:
    """The depth-first search of one buffer set: from a state, move an unfinished object
    straight to its goal (tried first) or park an object of the set that has not been
    parked (in one of the ``PARK_BRANCHES`` largest free regions of that state, clear
    of the unfinished objects' goals and of the corridors where it fits; with
    ``sampled``, also at the ``PARK_BRANCHES`` best of the sampler's poses).  Parking
    when it is needed, not up front, leaves the most room.  A state that failed is
    never searched again."""

    def __init__(self, ctx: PlanningContext, goal: np.ndarray, movers: list[int], corridors: list,
                 rng: np.random.Generator, timer: Timer, sampled: bool = False):
        self.ctx, self.goal, self.movers, self.corridors = ctx, goal, movers, corridors
        self.rng, self.timer, self.sampled = rng, timer, sampled
        self.queries = [PUSH_QUERIES]
        self.failed: set[tuple[bytes, frozenset, frozenset]] = set()

    def search(self, state: np.ndarray, to_park: frozenset) -> list[Action] | None:
        return self._dfs(state, frozenset(), to_park)

    def _dfs(self, state: np.ndarray, done: frozenset, to_park: frozenset) -> list[Action] | None:
        if len(done) == len(self.movers):
            return []
        key = (np.round(state, 6).tobytes(), done, to_park)
        if key in self.failed or self.timer.expired():
            return None
        ctx, goal = self.ctx, self.goal
        for o in self.movers:
            # an object to park moves to its goal only once parked (else the set was not needed)
            if o in done or o in to_park:
                continue
            a = self._move(state, o, goal[o])
            if a is not None and (rest := self._then(state, o, a, done | {o}, to_park)) is not None:
                return [a] + rest
        for o in sorted(to_park):
            for pose in self._parking(state, o, done):
                a = self._move(state, o, pose)
                if a is not None and (rest := self._then(state, o, a, done, to_park - {o})) is not None:
                    return [a] + rest
        self.failed.add(key)
        return None

    def _move(self, state: np.ndarray, o: int, target: np.ndarray) -> Action | None:
        """:func:`~remp_robot.planning.refine.direct_move`, except that a push found
        unreachable by the configuration-space map (:mod:`~remp_robot.planning.cspace`)
        gives its push-path query back."""
        ctx = self.ctx
        left = self.queries[0]
        a = direct_move(ctx, state, o, target, self.rng, self.queries, PUSH_S)
        if a is None and self.queries[0] < left:
            omap = ctx.pushes.maps.cached(state, o)
            if omap is not None and not omap.reachable(state[o], target):
                self.queries[0] += 1
        return a

    def _then(self, state, o, a, done, to_park):
        nxt = state.copy()
        nxt[o] = a.end
        return self._dfs(nxt, done, to_park)

    def _parking(self, state: np.ndarray, o: int, done: frozenset) -> np.ndarray:
        ctx = self.ctx
        unfinished = [k for k in self.movers if k not in done and k != o]
        goals = [ctx.goal_polys[k] for k in unfinished]
        poses = ctx.free.buffer_poses(state, o, avoid=goals, goals_to_keep=self.corridors, count=PARK_BRANCHES)
        if len(poses) == 0:
            poses = ctx.free.buffer_poses(state, o, goals_to_keep=goals + self.corridors, count=PARK_BRANCHES)
        if not self.sampled:
            return poses
        # the planners' own target samples, fewest unfinished goals covered first, then nearest
        sampled = ctx.sampler.candidates(state, o, self.rng, include_goal=False)
        if len(sampled):
            near = np.hypot(*(sampled[:, :2] - state[o, :2]).T)
            order = np.lexsort((near, ctx.goal_overlaps(o, sampled, unfinished)))
            poses = np.concatenate([poses, sampled[order[:PARK_BRANCHES]]])
        return poses


def _corridor_blockers(ctx: PlanningContext, state: np.ndarray, nodes: list[int], corridors: list) -> list[int]:
    """Objects at their goal whose footprint is in some push object's straight corridor."""
    if not corridors:
        return []
    region = shapely.union_all(corridors)
    moving = set(nodes)
    idle = [k for k in range(ctx.n) if k not in moving]
    polys = ctx.model.polygons(state)
    return [k for k in idle if shapely.intersects(region, polys[k])]
