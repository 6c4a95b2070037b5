"""The action lower bound: objects not at goal + a minimum feedback vertex set."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from remp_robot.model.scene import ObjectSpec, Primitive, Scene, Workspace
from remp_robot.planning.lower_bound import (
    action_lower_bound,
    dependency_graph,
    minimum_fvs,
    strongly_connected_components,
)

SQUARE = np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]])


def scene_of(*moves: tuple[tuple[float, float], tuple[float, float]]) -> Scene:
    """10 cm squares, one per (start xy, goal xy) pair, all at angle 0."""
    objs = tuple(
        ObjectSpec(f"o{k}", SQUARE, 0.04, Primitive.PICK_PLACE, np.array([*s, 0.0]), np.array([*g, 0.0]))
        for k, (s, g) in enumerate(moves)
    )
    return Scene("t", Workspace(0.78, 0.52), objs)


def test_swap_needs_one_extra_action():
    scene = scene_of(((0.2, 0.2), (0.5, 0.2)), ((0.5, 0.2), (0.2, 0.2)))
    g = dependency_graph(scene)
    assert set(g.edges) == {(0, 1), (1, 0)}
    assert len(g.fvs) == 1 and g.has_cycle
    assert action_lower_bound(scene) == scene.n + 1


def test_three_cycle_needs_one_extra_and_two_swaps_need_two():
    a, b, c = (0.15, 0.15), (0.4, 0.15), (0.65, 0.15)
    assert action_lower_bound(scene_of((a, b), (b, c), (c, a))) == 4
    d, e = (0.15, 0.4), (0.4, 0.4)
    assert action_lower_bound(scene_of((a, b), (b, a), (d, e), (e, d))) == 6


def test_chain_needs_n():
    a, b, c, free = (0.15, 0.2), (0.35, 0.2), (0.55, 0.2), (0.7, 0.4)
    scene = scene_of((a, b), (b, c), (c, free))  # o0 waits on o1, o1 on o2
    g = dependency_graph(scene)
    assert set(g.edges) == {(0, 1), (1, 2)}
    assert g.fvs == ()
    assert action_lower_bound(scene) == 3


def test_object_at_goal_adds_nothing():
    swap = [((0.2, 0.2), (0.5, 0.2)), ((0.5, 0.2), (0.2, 0.2))]
    scene = scene_of(*swap, ((0.65, 0.4), (0.65, 0.4)))
    g = dependency_graph(scene)
    assert g.nodes == (0, 1)
    assert action_lower_bound(scene) == 3


def test_nearly_at_goal_counts_by_iou():
    # 0.2 mm off: IoU ~0.996 >= 0.99, at goal; 5 mm off: IoU ~0.9, not at goal.
    assert action_lower_bound(scene_of(((0.3, 0.3), (0.3002, 0.3)))) == 0
    assert action_lower_bound(scene_of(((0.3, 0.3), (0.305, 0.3)))) == 1


def test_touching_footprints_are_no_dependency():
    # o0's goal touches o1's start along an edge (zero overlap area): no edge.
    scene = scene_of(((0.2, 0.4), (0.3, 0.2)), ((0.4, 0.2), (0.6, 0.4)))
    assert dependency_graph(scene).edges == ()
    # 1 mm of overlap (1e-4 m^2, far above 0.1 mm^2): an edge.
    scene = scene_of(((0.2, 0.4), (0.301, 0.2)), ((0.4, 0.2), (0.6, 0.4)))
    assert dependency_graph(scene).edges == ((0, 1),)


def test_rotated_goal_overlap():
    # o0's goal is rotated 45 deg: its corner reaches into o1's start.
    objs = (
        ObjectSpec("o0", SQUARE, 0.04, Primitive.PUSH, np.array([0.1, 0.4, 0.0]), np.array([0.3, 0.2, np.pi / 4])),
        ObjectSpec("o1", SQUARE, 0.04, Primitive.PUSH, np.array([0.4, 0.2, 0.0]), np.array([0.6, 0.4, 0.0])),
    )
    g = dependency_graph(Scene("t", Workspace(0.78, 0.52), objs))
    assert g.edges == ((0, 1),)  # corner reaches x = 0.3 + 0.0707 > 0.35


@pytest.mark.parametrize("edges, size", [
    ([], 0),
    ([(0, 1), (1, 2)], 0),
    ([(0, 1), (1, 0)], 1),
    ([(0, 1), (1, 2), (2, 0), (2, 3), (3, 2)], 1),  # node 2 breaks both cycles
    ([(0, 1), (1, 0), (2, 3), (3, 2)], 2),
    ([(a, b) for a in range(4) for b in range(4) if a != b], 3),
])
def test_minimum_fvs_known_graphs(edges, size):
    nodes = range(4)
    fvs = minimum_fvs(nodes, edges)
    assert len(fvs) == size
    assert _acyclic_without(nodes, edges, set(fvs))


def _acyclic_without(nodes, edges, removed) -> bool:
    keep = [v for v in nodes if v not in removed]
    adj = {v: {b for a, b in edges if a == v and b in keep} for v in keep}
    return all(len(c) == 1 for c in strongly_connected_components(keep, adj))


def test_minimum_fvs_matches_brute_force():
    rng = np.random.default_rng(7)
    for _ in range(150):
        n = int(rng.integers(2, 8))
        p = rng.uniform(0.1, 0.6)
        edges = [(a, b) for a in range(n) for b in range(n) if a != b and rng.random() < p]
        best = next(k for k in range(n + 1)
                    for sub in itertools.combinations(range(n), k)
                    if _acyclic_without(range(n), edges, set(sub)))
        fvs = minimum_fvs(range(n), edges)
        assert len(fvs) == best
        assert _acyclic_without(range(n), edges, set(fvs))


def test_bundled_example_case():
    from pathlib import Path

    import remp_robot
    from remp_robot.geometry.scene_rules import load_scene

    scene = load_scene(Path(remp_robot.__file__).parent / "data" / "scene-5.1.json")
    g = dependency_graph(scene)
    assert set(g.edges) == {(1, 0), (2, 0), (2, 1), (4, 2)}  # a chain-like DAG: no cycle
    assert action_lower_bound(scene) == 5
