"""PMMR's shaped reward (paper Sec. IV-D) and the rollout randomness schedule.

* ``R_o(s) = sum of r_o over objects at goal`` (``r_o``, and ``push_factor * r_o`` for
  push objects);
* ``R_g = 2 r_o N`` when every object is at goal;
* a state reached with cumulative action cost ``C`` scores
  ``R_i = max(0, (R_g if goal else R_o(s_i)) - C - R_b)``, ``R_b = R_o(root)``
  (0 with the ``--no-base-reward`` ablation);
* a simulation of ``m`` steps returns ``max(beta * max_{i<m} R_i, R_m) * gamma^m``.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from remp_robot.config import PMMRConfig


def object_rewards(pushed: np.ndarray, cfg: PMMRConfig) -> np.ndarray:
    """``(n,)`` reward of each object at its goal."""
    return np.where(pushed, cfg.r_o * cfg.push_factor, cfg.r_o)


def goal_reward(n: int, cfg: PMMRConfig) -> float:
    return 2.0 * cfg.r_o * n


def state_reward(at_goal: np.ndarray, per_object: np.ndarray, cost: float, base: float,
                 cfg: PMMRConfig) -> float:
    """``R_i`` of one state (see module docstring)."""
    value = goal_reward(len(at_goal), cfg) if bool(np.all(at_goal)) else float(per_object[at_goal].sum())
    return max(0.0, value - cost - base)


def returned_reward(rewards: Sequence[float], steps: int, cfg: PMMRConfig) -> float:
    """``max(beta * max(intermediate), final) * gamma^steps``; ``rewards[-1]`` is final."""
    final = rewards[-1]
    inter = max(rewards[:-1]) if len(rewards) > 1 else 0.0
    return max(cfg.beta * inter, final) * cfg.gamma ** steps


def random_action_probability(depth: int) -> float:
    """θ_sim(d) = max(-0.106 + 0.231 d - 0.013 d², 0.2): rises with depth."""
    return max(-0.106 + 0.231 * depth - 0.013 * depth * depth, 0.2)
