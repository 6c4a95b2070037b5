"""A lower bound on the number of actions that solve a case.

Every object that is not at its goal needs at least one action.  Beyond that, let
object ``i`` *depend on* ``j`` (edge ``i -> j``) when ``i``'s goal footprint overlaps
``j``'s start footprint: ``j`` must leave its start before ``i`` can be put down for
good.  If every object of a dependency cycle were moved exactly once (straight to its
goal), each would have to move before its predecessor on the cycle, which is
impossible; so the objects moved twice or more form a feedback vertex set (FVS) of the
graph, and

    actions >= (objects not at goal) + (size of a minimum FVS).

This holds for pick-n-place and push alike (a push also ends at a pose that must be
free).  It is the bound of Han et al. (2018) for pick-n-place, where it is tight when
buffers are free; with push-only objects it may be loose.

Overlap follows the format's rule (intersection area above 0.1 mm², no clearance
margin); "at goal" is the format's IoU >= 0.99 rule.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from remp_robot.geometry.collision import CollisionModel, Rules
from remp_robot.model.scene import Scene


@dataclass(frozen=True)
class DependencyGraph:
    """The dependency graph of a case's start state and a minimum FVS of it.

    ``nodes``: indices (scene object order) of the objects not at goal at start;
    ``edges``: ``(i, j)`` pairs, ``i``'s goal overlaps ``j``'s start, both in ``nodes``;
    ``fvs``: one minimum feedback vertex set (indices).
    """

    nodes: tuple[int, ...]
    edges: tuple[tuple[int, int], ...]
    fvs: tuple[int, ...]

    @property
    def lower_bound(self) -> int:
        return len(self.nodes) + len(self.fvs)

    @property
    def has_cycle(self) -> bool:
        return len(self.fvs) > 0


def dependency_graph(scene: Scene, state: np.ndarray | None = None,
                     model: CollisionModel | None = None) -> DependencyGraph:
    """Build the graph for ``scene`` from ``state`` (default: its start state).

    ``model``: whose overlap rule makes the edges (default: the format's, as the bound
    needs; a planner's model with its clearance margin gives the graph its moves face)."""
    model = CollisionModel(scene, Rules.formats()) if model is None else model
    state = scene.start_state if state is None else np.asarray(state, dtype=float)
    away = ~model.at_goal_mask(state)
    nodes = tuple(int(i) for i in np.nonzero(away)[0])
    goal = scene.goal_state
    edges: list[tuple[int, int]] = []
    for i in nodes:
        hits = model.conflicts(state, i, goal[i][None], others=nodes)[0]
        edges.extend((i, int(j)) for j in np.nonzero(hits)[0] if j != i)
    return DependencyGraph(nodes, tuple(edges), tuple(minimum_fvs(nodes, edges)))


def action_lower_bound(scene: Scene) -> int:
    """Objects not at goal plus a minimum FVS of the dependency graph (see module doc)."""
    return dependency_graph(scene).lower_bound


# ---------------------------------------------------------------------- FVS search
def minimum_fvs(nodes: Iterable[int], edges: Iterable[tuple[int, int]]) -> list[int]:
    """A minimum feedback vertex set of a directed graph (sorted node list).

    Exact: the graph is split into strongly connected components (scipy; an FVS only needs
    nodes on cycles, and components are independent), then each component is searched
    over subsets of increasing size.  Exponential in the size of the largest
    component, which is fine for the few dozen objects of a tabletop case.
    """
    nodes = sorted(set(nodes))
    adj: dict[int, set[int]] = {v: set() for v in nodes}
    for a, b in edges:
        if a != b and a in adj and b in adj:
            adj[a].add(b)
    out: list[int] = []
    for comp in strongly_connected_components(nodes, adj):
        if len(comp) > 1:
            out.extend(_component_fvs(comp, adj))
    return sorted(out)


def feedback_sets(nodes: Iterable[int], edges: Iterable[tuple[int, int]], extra: int = 0,
                  limit: int | None = None) -> list[tuple[int, ...]]:
    """The feedback vertex sets of sizes ``m .. m + extra`` (``m``: the minimum's), smaller
    first and, within a size, in the order of ``itertools.combinations`` over the sorted
    nodes; at most ``limit``.  A set larger than the minimum may hold nodes on no cycle
    (objects to park for another reason, e.g. a push's corridor)."""
    nodes = sorted(set(nodes))
    edges = list(edges)  # read twice: here and by minimum_fvs
    idx = {v: k for k, v in enumerate(nodes)}
    succ = [0] * len(nodes)
    for a, b in edges:
        if a != b and a in idx and b in idx:
            succ[idx[a]] |= 1 << idx[b]
    full = (1 << len(nodes)) - 1
    smallest = len(minimum_fvs(nodes, edges))
    out: list[tuple[int, ...]] = []
    for size in range(smallest, min(len(nodes), smallest + extra) + 1):
        for removed in combinations(range(len(nodes)), size):
            mask = full
            for k in removed:
                mask &= ~(1 << k)
            if acyclic(mask, succ):
                out.append(tuple(nodes[k] for k in removed))
                if limit is not None and len(out) >= limit:
                    return out
    return out


def _component_fvs(comp: Sequence[int], adj: dict[int, set[int]]) -> list[int]:
    idx = {v: k for k, v in enumerate(comp)}
    succ = [0] * len(comp)
    for v in comp:
        for w in adj[v]:
            if w in idx:
                succ[idx[v]] |= 1 << idx[w]
    full = (1 << len(comp)) - 1
    for size in range(1, len(comp)):
        for removed in combinations(range(len(comp)), size):
            mask = full
            for k in removed:
                mask &= ~(1 << k)
            if acyclic(mask, succ):
                return [comp[k] for k in removed]
    return list(comp[:-1])  # unreachable: removing all but one node leaves no cycle


def acyclic(mask: int, succ: list[int]) -> bool:
    """Whether the subgraph induced by the node bitmask ``mask`` has no cycle (Kahn)."""
    remaining = mask
    while remaining:
        # A node with no successor among the remaining ones can be peeled off.
        sinks = 0
        m = remaining
        while m:
            low = m & -m
            k = low.bit_length() - 1
            if succ[k] & remaining == 0:
                sinks |= low
            m ^= low
        if sinks == 0:
            return False
        remaining &= ~sinks
    return True


def strongly_connected_components(nodes: Sequence[int], adj: dict[int, set[int]]) -> list[list[int]]:
    """The strongly connected components (sorted node lists, sorted by first node), by
    ``scipy.sparse.csgraph.connected_components(connection="strong")``."""
    nodes = sorted(set(nodes))
    if not nodes:
        return []
    index = {v: k for k, v in enumerate(nodes)}
    pairs = [(index[a], index[b]) for a in nodes for b in adj.get(a, ()) if b in index]
    rows = np.array([p[0] for p in pairs], dtype=np.int64)
    cols = np.array([p[1] for p in pairs], dtype=np.int64)
    graph = coo_matrix((np.ones(len(pairs), np.int8), (rows, cols)), shape=(len(nodes), len(nodes)))
    _, labels = connected_components(graph, directed=True, connection="strong")
    comps: dict[int, list[int]] = {}
    for k, lab in enumerate(labels):
        comps.setdefault(int(lab), []).append(nodes[k])
    return sorted(comps.values(), key=lambda c: c[0])
