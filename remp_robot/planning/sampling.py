"""Candidate target poses for an object: the paper's four sampling criteria.

For object ``i`` in a state: (4) its goal pose first (direct to goal), (2) poses around
its goal and around its current pose, (1) uniform poses over the table, and (3) a grid
of poses tiled from its minimum rotated bounding rectangle (plus the grid turned 90°
unless the rectangle is nearly square), which reaches the table's edges and corners that
uniform sampling rarely hits.  Only poses valid in the state (inside, clear of the others
with the planner margin) are returned.  Rollouts use the smaller counts.
"""
from __future__ import annotations

import math

import numpy as np
import shapely

from remp_robot.config import SamplingConfig
from remp_robot.geometry.collision import CollisionModel
from remp_robot.model.pose import interpolate_segment


class PoseSampler:
    """Samples target poses; all randomness comes from the ``rng`` passed in."""

    def __init__(self, model: CollisionModel, cfg: SamplingConfig):
        self.model = model
        self.cfg = cfg
        self._grids: dict[int, np.ndarray] = {}

    # ------------------------------------------------------------------ grid
    def grid(self, i: int) -> np.ndarray:
        if i not in self._grids:
            self._grids[i] = self._make_grid(i)
        return self._grids[i]

    def _make_grid(self, i: int) -> np.ndarray:
        m = self.model
        poly = shapely.Polygon(m.local[i])
        rect = np.asarray(shapely.minimum_rotated_rectangle(poly).exterior.coords)[:4]
        e0, e1 = rect[1] - rect[0], rect[2] - rect[1]
        l0, l1 = float(np.hypot(*e0)), float(np.hypot(*e1))
        phi = math.atan2(e0[1], e0[0])
        center = rect.mean(axis=0)
        gap = 2.0 * m.rules.margin_m + 1e-3
        out = []
        variants = [(-phi, l0, l1)]
        if abs(l0 - l1) > 0.15 * max(l0, l1):
            variants.append((-phi + math.pi / 2, l1, l0))
        nx_max, ny_max = self.cfg.grid_max_cells
        for theta, w, h in variants:
            nx = min(nx_max, int((m.width + gap) // (w + gap)))
            ny = min(ny_max, int((m.depth + gap) // (h + gap)))
            if nx < 1 or ny < 1:
                continue
            xs = (np.arange(nx) + 0.5) * (m.width / nx)
            ys = (np.arange(ny) + 0.5) * (m.depth / ny)
            c, s = math.cos(theta), math.sin(theta)
            off = np.array([c * center[0] - s * center[1], s * center[0] + c * center[1]])
            gx, gy = np.meshgrid(xs, ys, indexing="ij")
            cells = np.column_stack([gx.ravel() - off[0], gy.ravel() - off[1], np.full(gx.size, theta)])
            out.append(cells)
        return np.concatenate(out) if out else np.zeros((0, 3))

    # ------------------------------------------------------------------ sampling
    def _around(self, pose: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
        lo, hi = self.cfg.offset_min_m, self.cfg.offset_max_m
        mag = rng.uniform(lo, hi, size=(k, 2)) * rng.choice([-1.0, 1.0], size=(k, 2))
        th = rng.uniform(-math.pi, math.pi, size=k)
        return np.column_stack([pose[0] + mag[:, 0], pose[1] + mag[:, 1], th])

    def _uniform(self, k: int, rng: np.random.Generator) -> np.ndarray:
        m = self.model
        return np.column_stack([rng.uniform(0, m.width, k), rng.uniform(0, m.depth, k),
                                rng.uniform(-math.pi, math.pi, k)])

    def candidates(self, state: np.ndarray, i: int, rng: np.random.Generator, rollout: bool = False,
                   at_goal: bool | None = None, polys: np.ndarray | None = None,
                   include_goal: bool = True) -> np.ndarray:
        """Valid target poses for object ``i`` in ``state``, goal pose first when valid."""
        c = self.cfg
        goal = self.model.scene.objects[i].goal
        if at_goal is None:
            at_goal = self.model.at_goal(i, state[i])
        if rollout:
            n_goal, n_uni, n_cur = c.rollout_around_goal, c.rollout_uniform, c.rollout_around_current
        else:
            n_goal = c.around_goal_at_goal if at_goal else c.around_goal
            n_uni, n_cur = c.uniform, c.around_current
        parts = [self.model.nearest_goal(i, state[i])[None]] if include_goal and not at_goal else []
        parts += [self._around(goal, n_goal, rng), self._uniform(n_uni, rng)]
        grid = self.grid(i)
        if rollout and len(grid):
            k = int(round(len(grid) * c.rollout_grid_fraction))
            grid = grid[rng.choice(len(grid), size=k, replace=False)] if k < len(grid) else grid
        parts += [grid, self._around(state[i], n_cur, rng)]
        poses = np.concatenate([p for p in parts if len(p)])
        ok = self.model.valid_poses(state, i, poses, polys=polys)
        return poses[ok]

    def toward(self, state: np.ndarray, i: int, step_m: float, step_rad: float,
               polys: np.ndarray | None = None) -> np.ndarray:
        """Valid poses on the straight SE(2) line from ``state[i]`` toward its goal.

        Translation and rotation advance together, in steps of ``step_m`` / ``step_rad``
        (whichever needs more steps), so a pure rotation or a pure translation both give
        candidates.  Ordered from the farthest (closest to the goal) to the nearest.
        """
        poses = interpolate_segment(state[i], self.model.nearest_goal(i, state[i]), step_m, step_rad)[::-1]
        return poses[self.model.valid_poses(state, i, poses, polys=polys)]
