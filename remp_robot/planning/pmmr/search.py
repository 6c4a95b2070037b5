"""One PMMR search: tree parallelism with virtual loss over a pool of workers.

The tree lives in this process.  Selection walks down by Eq. 2 (virtual visits count
as visits that returned nothing yet), adding a virtual visit to every node on the way;
the selected node gets a new child from its sampled targets (progressive widening:
``ceil(k · visits^alpha)`` children at most), and a worker makes the child's action
and rolls out from it.  When the result comes back it is backed up along the path and
the virtual visits are released.  Up to one simulation per worker is in flight.

Rollouts that reach the goal are whole solutions (tree path + rollout actions): the
best one is kept (fewest actions, then cost), and the search stops early once it has
a proved bound's length (the action lower bound's, or the corridor bound's).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from remp_robot.model.plan import Action
from remp_robot.planning.clock import Budget, ClockKind, RunMeter, wall_end
from remp_robot.planning.context import PlanningContext, draw_seed
from remp_robot.planning.lower_bound import dependency_graph
from remp_robot.planning.parallel import WAIT_FACTOR, JobPool
from remp_robot.planning.pmmr.reward import object_rewards, returned_reward, state_reward
from remp_robot.planning.pmmr.rollout import SimJob, SimResult, simulate
from remp_robot.planning.pmmr.tree import Node, add_virtual, backup, release, reset_stats, ucb
from remp_robot.planning.refine import drop_needless_moves

# A found solution with fewer than the best's actions + MERGE_SLACK gets its needless
# moves merged (planning/refine.py) before it is compared, within MERGE_S of wall time.
MERGE_SLACK = 3
MERGE_S = 1.0

log = logging.getLogger(__name__)


@dataclass
class Solution:
    actions: list[Action]
    cost: float

    def better_than(self, other: "Solution | None") -> bool:
        return other is None or (len(self.actions), self.cost) < (len(other.actions), other.cost)


@dataclass
class SearchStats:
    simulations: int = 0
    failed_children: int = 0
    immediate: int = 0
    stop: str = "budget"


class Search:
    """A search tree over one scene, re-rooted after every committed action."""

    def __init__(self, ctx: PlanningContext, pool: JobPool, rng: np.random.Generator, root_state: np.ndarray):
        self.ctx = ctx
        self.cfg = ctx.cfg.pmmr
        self.pool = pool
        self.rng = rng
        n = ctx.n
        self.max_depth = self.cfg.max_depth or 2 * n + 2
        self.rollout_len = max(1, round(self.cfg.rollout_fraction * self.max_depth))
        self.per_object = object_rewards(ctx.pushed, self.cfg)
        self.root = self._node(np.asarray(root_state, dtype=float), 0, 0.0, None, None)
        self.best: Solution | None = None
        self.max_solution = 10**9  # longest solution worth keeping (actions left)
        self._rebase()

    # ------------------------------------------------------------------ nodes
    def _node(self, state, depth, cost, parent, action) -> Node:
        return Node(state=state, at_goal=self.ctx.model.at_goal_mask(state), depth=depth, cost=cost,
                    parent=parent, action=action)

    def _child(self, parent: Node, action: Action) -> Node:
        """A new child of ``parent`` reached by ``action`` (added to its children)."""
        state = parent.state.copy()
        state[self.ctx.scene.index(action.object_id)] = action.end
        child = self._node(state, parent.depth + 1, parent.cost + action.cost, parent, action)
        parent.children.append(child)
        return child

    def _rebase(self) -> None:
        self.base = float(self.per_object[self.root.at_goal].sum()) if self.cfg.base_reward else 0.0
        self.lower_bound = dependency_graph(self.ctx.scene, self.root.state).lower_bound

    def proved_shortest(self, actions: int) -> bool:
        """Whether no plan from the root has fewer than ``actions`` actions (the lower
        bound, or the corridor bound: :meth:`PlanningContext.proved_shortest`)."""
        return self.ctx.proved_shortest(self.root.state, actions, self.lower_bound)

    def _targets(self, node: Node) -> list[tuple[int, np.ndarray]]:
        """Sampled moves of a node, in the order children are made from them.

        Direct-to-goal moves first; then moves that clear the corridor of a blocked push
        (:meth:`_clearing`); then, shuffled, the moves that need no path search
        (pick-n-place, straight pushes); last, shuffled, a few pushes that need OMPL
        (each may cost a push-path search, and many such targets are unreachable).
        """
        ctx = self.ctx
        polys = ctx.model.polygons(node.state)
        first, cheap, curved = [], [], []
        clearing = self._clearing(node, polys)
        for i in range(ctx.n):
            poses = ctx.sampler.candidates(node.state, i, self.rng, at_goal=bool(node.at_goal[i]), polys=polys)
            if len(poses) == 0:
                continue
            skip = 0
            if not node.at_goal[i] and ctx.model.at_goal(i, poses[0]):
                first.append((i, poses[0]))
                skip = 1
            others = poses[skip:]
            if not ctx.pushed[i]:
                cheap.extend((i, p) for p in others)
                continue
            straight = ctx.pushes.straight_valid_many(node.state, i, node.state[i], others, polys)
            cheap.extend((i, p) for p in others[straight])
            rest = others[~straight]
            rest = rest[self.rng.permutation(len(rest))][: self.cfg.max_push_targets]
            curved.extend((i, p) for p in rest)
        cheap = [cheap[k] for k in self.rng.permutation(len(cheap))]
        curved = [curved[k] for k in self.rng.permutation(len(curved))]
        return first + clearing + cheap + curved

    def _clearing(self, node: Node, polys) -> list[tuple[int, np.ndarray]]:
        """Buffer poses for the objects on the straight corridor of each unfinished push
        object whose goal is free but whose straight push is blocked (the corridor and,
        where possible, the other unfinished goals kept clear), from the largest free
        regions of the table (:mod:`remp_robot.planning.buffers`)."""
        count = self.cfg.clearing_targets
        ctx, state = self.ctx, node.state
        model = ctx.model
        if count == 0:
            return []
        unfinished = [int(i) for i in np.nonzero(~node.at_goal)[0]]
        out: list[tuple[int, np.ndarray]] = []
        seen: set[int] = set()
        for i in unfinished:
            if not ctx.pushed[i]:
                continue
            goal = model.nearest_goal(i, state[i])
            if not model.valid_poses(state, i, goal[None], polys=polys)[0]:
                continue  # the goal itself is taken: its occupants are moved by the usual samples
            path = np.array([state[i], goal])
            hits = sorted(j for j in model.path_conflicts(state, i, path) if j >= 0 and j not in seen)
            if not hits:
                continue
            corridor = ctx.swept(i, path)
            for j in hits:
                seen.add(j)
                keep = [ctx.goal_polys[k] for k in unfinished if k not in (i, j)]
                poses = ctx.free.buffer_poses(state, j, avoid=[corridor], goals_to_keep=keep, count=count, polys=polys)
                out.extend((j, p) for p in poses)
        return out

    # ------------------------------------------------------------------ selection
    def _select(self) -> tuple[list[Node], Node, str]:
        """Walk down by Eq. 2; returns the path, its last node and what to do there.

        ``"grow"``: make a new child of the node; ``"leaf"``: evaluate the node's own
        state (goal, depth limit, or no move left); ``"busy"``: the only way on is a
        child still being made, wait for it.
        """
        node = self.root
        path = [node]
        cfg = self.cfg
        while True:
            if node.terminal or node.depth >= self.max_depth or node.dead:
                return path, node, "leaf"
            allowed = max(1, math.ceil(cfg.widening_k * (node.visits + node.virtual) ** cfg.widening_alpha))
            can_grow = node.targets is None or len(node.targets) > 0
            if can_grow and len(node.children) < allowed:
                return path, node, "grow"
            live = [c for c in node.children if not c.dead]
            if not live:
                if can_grow:
                    return path, node, "grow"
                if node.pending:
                    return path, node, "busy"
                node.dead = True  # no valid move from here, and none on the way
                return path, node, "leaf"
            node = max(live, key=lambda ch: ucb(ch, path[-1], cfg.c))
            path.append(node)

    def _leaf_reward(self, node: Node) -> float:
        r = state_reward(node.at_goal, self.per_object, node.cost, self.base, self.cfg)
        return returned_reward([r], node.depth, self.cfg)

    # ------------------------------------------------------------------ results
    def _accept(self, path: list[Node], parent: Node, res: SimResult, stats: SearchStats) -> None:
        stats.simulations += 1
        if res.action is None:
            stats.failed_children += 1
            release(path)
            return
        child = self._child(parent, res.action)
        child.virtual += 1  # the child joins the simulation's path before the backup
        backup(path + [child], res.reward, self.cfg.top_k)
        if child.terminal or res.solved:
            actions = child.path_actions() + list(res.rollout)
            if self.ctx.cfg.planning.merge_moves and (self.best is None
                                                      or len(actions) < len(self.best.actions) + MERGE_SLACK):
                actions = drop_needless_moves(self.ctx, self.ctx.scene, actions, draw_seed(self.rng),
                                              deadline=time.monotonic() + MERGE_S, start=self.root.state)
            sol = Solution(actions, sum(a.cost for a in actions))
            if len(actions) <= self.max_solution and sol.better_than(self.best):
                self.best = sol
                log.debug("pmmr: solution with %d actions (bound %d)", len(actions), self.lower_bound)

    def inject(self, actions: list[Action]) -> None:
        """Add a known solution from the root to the tree (e.g. a warm start).

        Its nodes become children along the path, its reward is backed up once as if
        a simulation had returned it, and it becomes the best solution.
        """
        node, path = self.root, [self.root]
        for a in actions:
            node = self._child(node, a)
            path.append(node)
            if node.depth >= self.max_depth:
                break
        rewards = []
        for n in path[1:]:
            rewards.append(state_reward(n.at_goal, self.per_object, n.cost, self.base, self.cfg))
        if rewards:
            add_virtual(path)
            backup(path, returned_reward(rewards, len(rewards), self.cfg), self.cfg.top_k)
        sol = Solution(list(actions), sum(a.cost for a in actions))
        if len(actions) <= self.max_solution and sol.better_than(self.best):
            self.best = sol

    # ------------------------------------------------------------------ search
    def run(self, budget_s: float, hard_deadline: float | None = None) -> SearchStats:
        """Search for ``budget_s`` seconds of the planner's clock (or until an early stop)
        from the current root; never past ``hard_deadline`` (``time.monotonic()``).

        Under the cpu clock the budget is the CPU time of this process and of the
        simulations the workers returned, per worker (:class:`RunMeter`)."""
        cfg = self.cfg
        stats = SearchStats()
        clock = ClockKind(self.ctx.cfg.planning.clock)
        meter = RunMeter(clock, self.pool.workers)
        hard_wall = wall_end(hard_deadline)

        def left() -> float:
            return min(budget_s - meter.elapsed(), hard_wall - time.time())

        in_flight: dict = {}
        # "solution_visits" counts from a solution found in this search (not one inherited
        # from a warm start or an earlier decision).
        best_at_start = self.best
        first_solution_visits: int | None = None
        workers = self.pool.workers
        while True:
            if left() <= 0:
                break
            with meter.paused():  # a bound's proof is not the search's time
                stop = self._early_stop(first_solution_visits)
            if stop:
                stats.stop = stop
                break
            spins = 0
            while len(in_flight) < workers and spins < 64 and left() > 0:
                spins += 1
                path, node, kind = self._select()
                if kind == "busy":
                    break
                add_virtual(path)
                if kind == "leaf":
                    backup(path, self._leaf_reward(node), cfg.top_k)
                    stats.immediate += 1
                    continue
                if node.targets is None:
                    node.targets = self._targets(node)
                if not node.targets:
                    release(path)  # the next selection sees the node as exhausted
                    continue
                i, target = node.targets.pop(0)
                rest = max(0.01, left())
                push_time = min(self.ctx.cfg.push_path.search_time_s, rest)
                job = SimJob(node.state, i, target, node.depth + 1, node.cost, self.base, self.max_depth,
                             self.rollout_len, draw_seed(self.rng), Budget.of(clock, rest, hard_wall), push_time)
                node.pending += 1
                in_flight[self.pool.submit(simulate, job)] = (path, node)
            if self.root.dead:
                stats.stop = "exhausted"
                break
            if not in_flight:
                continue
            # under the cpu clock the budget moves on only as results come back: wait
            # for one (each job is bounded itself), within the wall bound
            wait_s = left() if clock is ClockKind.WALL else min(hard_wall - time.time(), WAIT_FACTOR * max(0.01, left()))
            done = self.pool.wait(list(in_flight), timeout=max(0.0, wait_s))
            for fut in done:
                path, node = in_flight.pop(fut)
                node.pending -= 1
                try:
                    res = fut.result()
                except Exception as e:  # a worker that crashed or raised: the child is lost
                    log.error("pmmr: a simulation failed (%s: %s)", type(e).__name__, e, exc_info=e)
                    release(path)
                    stats.failed_children += 1
                    continue
                if not self.pool.in_process:
                    meter.add_worker(res.cpu_s)
                self._accept(path, node, res, stats)
            if self.best is not best_at_start and first_solution_visits is None:
                first_solution_visits = self.root.visits
        for fut, (path, node) in in_flight.items():  # abandoned: their results are ignored
            self.pool.cancel(fut)
            node.pending -= 1
            release(path)
        return stats

    def _early_stop(self, first_solution_visits: int | None) -> str | None:
        cfg = self.cfg
        root = self.root
        if root.visits >= cfg.max_root_visits:
            return "max_root_visits"
        if self.best is not None:
            if cfg.stop_at_lower_bound and self.proved_shortest(len(self.best.actions)):
                return "lower_bound"
            if first_solution_visits is not None and root.visits - first_solution_visits >= cfg.solution_visits:
                return "solution_visits"
        if any(c.terminal for c in root.children) and root.visits >= cfg.goal_child_visits:
            return "goal_child"
        return None

    # ------------------------------------------------------------------ decisions
    def best_child(self) -> Node | None:
        kids = [c for c in self.root.children if c.visits > 0]
        if not kids:
            return None
        goal = [c for c in kids if c.terminal]
        if goal:
            return min(goal, key=lambda c: c.action.cost)
        return max(kids, key=lambda c: (c.q(), c.visits))

    def solution_child(self) -> Node | None:
        """The root child the best known solution starts with."""
        if self.best is None or not self.best.actions:
            return None
        first = self.best.actions[0]
        for c in self.root.children:
            if c.action is first:
                return c
        # the solution's first move came from a rollout: add it to the tree
        return self._child(self.root, first)

    def add_child(self, action: Action) -> Node:
        """A root child reached by ``action`` (e.g. a fallback move from outside the search)."""
        return self._child(self.root, action)

    def commit(self, child: Node) -> None:
        """Make ``child`` the root (its subtree and sampled targets are kept, stats reset).

        Rewards below it were measured against the old root's base reward and costs,
        so they are discarded; what is reused is the expensive part, the states with
        their validated actions (push paths) and sampled targets.  The best solution
        is kept when it starts with the committed action.
        """
        moved = child.action
        if self.best is not None and self.best.actions and self.best.actions[0] is moved:
            self.best = Solution(self.best.actions[1:], self.best.cost - moved.cost)
        else:
            self.best = None
        d0, c0 = child.depth, child.cost
        child.parent = None
        child.action = None
        stack = [child]
        while stack:
            n = stack.pop()
            n.depth -= d0
            n.cost -= c0
            stack.extend(n.children)
        reset_stats(child)
        self.root = child
        self._rebase()
