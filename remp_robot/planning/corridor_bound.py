"""A lower bound that counts push corridors: the fewest actions any plan of the planner's
action model can have, proved by an exact search of a relaxed problem.

The dependency-graph bound (:mod:`remp_robot.planning.lower_bound`) only asks that the
objects moved more than once break every cycle of "my goal covers your start".  A push
also needs a path: an object pushed once, straight from its start to its goal, must find
a collision-free corridor among the objects standing where they stand at that moment.
This module decides, for each set ``M`` of objects moved more than once, whether the
objects outside ``M`` can be moved once each, in some order, under a relaxation of the
planner's rules:

* an object of ``M`` that is picked (or pushed three times or more, or starts at its
  goal) leaves at the very start and comes back onto its goal at the very end, and while
  away it takes up no room (a real plan parks it somewhere, which can only block more,
  and leaving earlier only frees room); its return is checked only against the objects
  that never move;
* an object of ``M`` pushed exactly twice leaves and comes back where the search puts
  it; while away it takes up no room, but some pose must lie both in the component of
  its start in its configuration-space map when it leaves and in the component of a free
  goal pose when it comes back;
* an object outside ``M`` moves once, onto its goal (or a pose equivalent under its
  footprint's symmetry), where it must not conflict with any object then standing (the
  planner's :class:`~remp_robot.geometry.collision.CollisionModel` rule: its overlap and
  pair margins);
* a pushed object outside ``M`` also needs its start and goal in one connected component
  of its configuration-space map among those objects
  (:class:`~remp_robot.planning.cspace.ObjectMap.reachable`, which says "no" only when no
  push path keeping the planner's rules exists).

Every real plan passes these tests, so when no order works for any ``M`` of a given cost,
no plan of that many actions exists.  The cost of ``M`` is one action for each of its
objects away from their goals moved twice, two for one pushed three times or more, and
two for each that starts at its goal (away and back), on top of one action for every
object away from its goal:

    actions >= (objects away from their goals) + min over feasible M of cost(M).

The search is over the subsets of the moved-once objects on their goals (a bitmask) and
where the twice-pushed objects are, memoised, so it takes milliseconds for the few
objects of a tabletop case; the maps (about 50 ms each) are the expensive part and are
built only for the pushes the orders reach, at most ``max_maps`` of them.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from remp_robot.geometry.collision import CollisionModel
from remp_robot.planning.cspace import CSpaceMaps, ObjectMap
from remp_robot.planning.lower_bound import acyclic

log = logging.getLogger(__name__)

AWAY_M = 1.0e3  # where an object of M is put while it is away: far off any map
MAX_MAPS = 400  # maps one bound may build (each takes tens of milliseconds)


@dataclass(frozen=True)
class CorridorBound:
    """What the relaxed search proved from one state.

    ``bound``: no plan of the planner's action model from that state has fewer actions.
    ``moved_twice``: the objects (scene indices) of a cheapest feasible ``M`` (the
    relaxation's witness); ``None`` when the search stopped first (``stopped``).
    ``order``: with the witness, the order in which its moved-once objects can go to their
    goals under the relaxation (M's objects leave before and come back after).
    ``stopped``: ``""`` (the bound is the relaxation's optimum), ``"up_to"`` (it reached
    the caller's ``up_to``) or ``"maps"`` (the map budget ran out: ``bound`` is the cost
    level below the one it was testing).
    ``maps``: configuration-space maps built for it.
    """

    bound: int
    moved_twice: tuple[int, ...] | None
    order: tuple[int, ...]
    stopped: str
    maps: int


def corridor_bound(model: CollisionModel, state: np.ndarray | None = None, up_to: int | None = None,
                   maps: CSpaceMaps | None = None, max_maps: int = MAX_MAPS) -> CorridorBound:
    """The bound from ``state`` (default: the scene's start) under ``model``'s rules.

    ``up_to``: stop once the bound reaches this many actions (a known plan's length: a
    plan that long is then proved optimal); default: search until a set is feasible.
    ``maps``: a map cache to use (e.g. the push planner's); ``max_maps``: at most this many
    maps are built."""
    return _Relaxation(model, state, maps, max_maps).bound(up_to)


class _OutOfMaps(Exception):
    pass


class _Relaxation:
    """The relaxed problem of one state (see the module docstring)."""

    def __init__(self, model: CollisionModel, state: np.ndarray | None, maps: CSpaceMaps | None, max_maps: int):
        scene = model.scene
        self.model = model
        self.state = np.array(scene.start_state if state is None else state, dtype=float)
        self.goal = scene.goal_state
        self.maps = CSpaceMaps(model, sure=False) if maps is None else maps
        self.max_maps = max_maps
        self.pushed = scene.pushed_mask
        n = model.n
        at_goal = model.at_goal_mask(self.state)
        self.away = [i for i in range(n) if not at_goal[i]]
        self.fixed = [i for i in range(n) if at_goal[i]]
        self.options = {i: model.goal_options(i) for i in self.away}
        # Per object away and per goal option: bitmasks of the objects that conflict with
        # it there while they stand at their current pose / at their goal.
        self.here_block: dict[int, list[int]] = {}
        self.goal_block: dict[int, list[int]] = {}
        for i in self.away:
            here = model.conflicts(self.state, i, self.options[i])
            there = model.conflicts(self.goal, i, self.options[i])
            self.here_block[i] = [_mask(row) for row in here]
            self.goal_block[i] = [_mask(row) for row in there]
        # i -> j when j, standing where it is, blocks every goal option of i: j must move
        # first (or be in M).  A cycle among the moved-once objects rules an M out at once.
        self.succ = [0] * n
        for i in self.away:
            every = ~0
            for b in self.here_block[i]:
                every &= b
            self.succ[i] = every & ((1 << n) - 1)
        self._maps_built = 0
        self._maps: dict[tuple[int, int, int], ObjectMap] = {}

    # ------------------------------------------------------------------ the bound
    def bound(self, up_to: int | None) -> CorridorBound:
        base = len(self.away)
        cap = None if up_to is None else up_to - base
        cost = 0
        try:
            for cost, moved, loose in self._candidates():
                if cap is not None and cost >= cap:
                    return CorridorBound(up_to, None, (), "up_to", self._maps_built)
                order = self._order(moved, loose)
                if order is not None:
                    return CorridorBound(base + cost, tuple(sorted(moved | loose)), order, "", self._maps_built)
        except _OutOfMaps:
            log.debug("corridor bound: map budget spent at cost %d", cost)
            return CorridorBound(base + cost, None, (), "maps", self._maps_built)
        raise AssertionError("corridor bound: no feasible set")  # moving all away and back always is

    def _candidates(self):
        """``(cost, twice, loose)`` cheapest first: ``twice``, objects away from their goals
        moved exactly twice; ``loose``, objects whose moves are not constrained (a pushed
        object moved three times or more, two actions on top of its first; an object at its
        goal moved away and back, two).  Only sets whose moved-once objects have no cycle of
        "blocks every goal option of" are given (the others cannot be ordered)."""
        away, fixed = self.away, self.fixed
        pushed = [i for i in away if self.pushed[i]]
        n = self.model.n
        full = _mask(i in away for i in range(n))
        for cost in range(len(away) + 2 * len(fixed) + 1):
            for b in range(min(len(fixed), cost // 2) + 1):
                for c in range(min(len(pushed), (cost - 2 * b) // 2) + 1):
                    a = cost - 2 * b - 2 * c
                    if a > len(away) - c:
                        continue
                    for parked in combinations(fixed, b):
                        for thrice in combinations(pushed, c):
                            rest = [i for i in away if i not in thrice]
                            for twice in combinations(rest, a):
                                if acyclic(full & ~_mask(i in twice or i in thrice for i in range(n)), self.succ):
                                    yield cost, frozenset(twice), frozenset(thrice + parked)

    def _order(self, twice: frozenset[int], loose: frozenset[int]) -> tuple[int, ...] | None:
        """The moves of a plan that passes the relaxation, or ``None``: scene indices, a
        pushed object of ``twice`` listed where it is pushed away and where it is pushed
        back; the others moved more than once (away from the start to the end) are not
        listed."""
        n = self.model.n
        moved = twice | loose
        stay = _mask(i in self.fixed and i not in moved for i in range(n))
        picked = [i for i in moved if i in loose or not self.pushed[i]]
        for i in picked:  # they come back last, checked only against what never moves
            if i in self.options and not any((b & stay) == 0 for b in self.here_block[i]):
                return None
            if i in self.fixed and self.model.conflicts(self.state, i, self.goal[i][None],
                                                        others=[j for j in self.fixed if j not in moved]).any():
                return None
        once = [i for i in self.away if i not in moved]
        pushed = sorted(i for i in twice if self.pushed[i])
        dead: set[tuple] = set()
        path: list[int] = []

        def search(done: int, away: tuple) -> bool:
            """``done``: objects standing on their goals (moved once, or pushed back);
            ``away``: per pushed object of M, ``None`` before it leaves, else where the
            others stood when it left (``(here, there)`` masks), ``()`` once it is back."""
            here = stay | _mask(i in once and not done >> i & 1 for i in range(n)) | \
                _mask(i in pushed and away[pushed.index(i)] is None for i in range(n))
            key = (done, away)
            if key in dead:
                return False
            if all(done >> i & 1 for i in once) and all(w == () for w in away):
                return True
            for i in once:
                if not done >> i & 1 and self._can_move(i, here, done):
                    path.append(i)
                    if search(done | 1 << i, away):
                        return True
                    path.pop()
            for k, i in enumerate(pushed):
                w = away[k]
                if w is None:  # push it away: to a pose checked when it comes back
                    nxt, now_done = away[:k] + ((here & ~(1 << i), done),) + away[k + 1:], done
                elif w != () and self._can_return(i, w, here, done):  # push it back
                    nxt, now_done = away[:k] + ((),) + away[k + 1:], done | 1 << i
                else:
                    continue
                path.append(i)
                if search(now_done, nxt):
                    return True
                path.pop()
            dead.add(key)
            return False

        return tuple(path) if search(0, (None,) * len(pushed)) else None

    def _can_move(self, i: int, here: int, there: int) -> bool:
        """Whether ``i`` may go from where it stands to its goal while the objects in
        ``here`` stand where they stood and those in ``there`` on their goals (the others
        are away)."""
        for k in self._free_options(i, here, there):
            if not self.pushed[i] or self._map(i, here, there).reachable(self.state[i], self.options[i][k]):
                return True
        return False

    def _can_return(self, i: int, left: tuple[int, int], here: int, there: int) -> bool:
        """Whether the pushed ``i``, which left its start when ``left`` (``(here, there)``)
        stood, can come back to its goal now: some pose in the component of its start then
        lies in the component of a free goal option now."""
        options = self._free_options(i, here, there)
        if not options:
            return False
        then, now = self._map(i, *left), self._map(i, here, there)
        start = then.grid.cell(*map(float, self.state[i]))
        for k in options:
            goal = now.grid.cell(*map(float, self.options[i][k]))
            if start is None or goal is None or then.labels[start] < 0 or now.labels[goal] < 0:
                return True  # off the grid or on a blocked cell (numerics): no conclusion
            if ((then.labels == then.labels[start]) & (now.labels == now.labels[goal])).any():
                return True
        return False

    def _free_options(self, i: int, here: int, there: int) -> list[int]:
        """The goal options of ``i`` that conflict with no object standing."""
        return [k for k, (h, t) in enumerate(zip(self.here_block[i], self.goal_block[i]))
                if not (h & here & ~(1 << i)) and not (t & there & ~(1 << i))]

    def _map(self, i: int, here: int, there: int) -> ObjectMap:
        """``i``'s map with the objects in ``here`` where they stand, in ``there`` on their
        goals, the others away."""
        key = (i, here & ~(1 << i), there & ~(1 << i))
        if key not in self._maps:
            state = self.state.copy()
            for j in range(self.model.n):
                if j == i or here >> j & 1:
                    continue
                state[j] = self.goal[j] if there >> j & 1 else (AWAY_M, AWAY_M, 0.0)
            omap = self.maps.cached(state, i)
            if omap is None:
                if self._maps_built >= self.max_maps:
                    raise _OutOfMaps
                omap = self.maps.get(state, i)
                self._maps_built += 1
            self._maps[key] = omap
        return self._maps[key]


def _mask(bits) -> int:
    out = 0
    for k, b in enumerate(bits):
        if b:
            out |= 1 << k
    return out
