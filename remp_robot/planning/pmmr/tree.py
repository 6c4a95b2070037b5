"""The search tree: nodes, virtual-loss UCB selection (Eq. 2), top-k Q, backup."""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from remp_robot.model.plan import Action


@dataclass(eq=False)
class Node:
    """A state reached from the root by ``path`` of actions.

    ``targets``: the sampled target moves ``(object index, pose)`` not yet tried as
    children (``None`` until the node is expanded); ``at_goal`` is computed from this
    node's own state (the authors' code used the parent's, so goal states were never
    terminal).
    """

    state: np.ndarray
    at_goal: np.ndarray
    depth: int
    cost: float
    parent: "Node | None" = None
    action: Action | None = None
    children: list["Node"] = field(default_factory=list)
    targets: list[tuple[int, np.ndarray]] | None = None
    visits: int = 0
    virtual: int = 0
    top: list[float] = field(default_factory=list)  # min-heap of the best rewards
    dead: bool = False  # no valid move from here (targets used up, none pending, no live child)
    pending: int = 0  # children being made by workers right now

    @property
    def terminal(self) -> bool:
        return bool(self.at_goal.all())

    def q(self) -> float:
        """Mean of the top-k rewards (0 before any)."""
        return sum(self.top) / len(self.top) if self.top else 0.0

    def record(self, reward: float, k: int) -> None:
        if len(self.top) < k:
            heapq.heappush(self.top, reward)
        elif reward > self.top[0]:
            heapq.heapreplace(self.top, reward)

    def path_actions(self) -> list[Action]:
        out = []
        n: Node | None = self
        while n is not None and n.action is not None:
            out.append(n.action)
            n = n.parent
        return out[::-1]


def ucb(child: Node, parent: Node, c: float) -> float:
    """Eq. 2 with virtual loss: Q·N/(N+VN) + c·sqrt(ln(Np+VNp)/(N+VN))."""
    n = child.visits + child.virtual
    if n == 0:
        return math.inf
    total = max(parent.visits + parent.virtual, 1)
    return child.q() * child.visits / n + c * math.sqrt(math.log(total) / n)


def add_virtual(path: list[Node]) -> None:
    for n in path:
        n.virtual += 1


def backup(path: list[Node], reward: float, k: int) -> None:
    """Record a simulation's reward on ``path`` (root first) and release its virtual visit."""
    for n in path:
        n.visits += 1
        n.virtual -= 1
        n.record(reward, k)


def release(path: list[Node]) -> None:
    """Release virtual visits of a simulation that produced nothing (e.g. no push path)."""
    for n in path:
        n.virtual -= 1


def reset_stats(root: Node) -> None:
    """Forget visits and rewards below ``root`` (kept: states, children, targets)."""
    stack = [root]
    while stack:
        n = stack.pop()
        n.visits = n.virtual = n.pending = 0
        n.top = []
        stack.extend(n.children)
