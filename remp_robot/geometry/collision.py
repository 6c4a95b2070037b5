"""Collision and containment tests for one scene, with a clearance margin.

:class:`CollisionModel` answers "may object ``i`` stand at these poses while the others
stand where ``state`` puts them?" for many poses at once.  Two rule sets use it:

* the *format rules* of ``remp-plan/1`` (``margin_m = 0``): overlap means an
  intersection area above 0.1 mm², containment allows 0.1 mm outside the table;
* the *planner rules*: every pair keeps ``margin_m`` of clearance on top of that.

The margin must never make a valid case unsolvable, so the clearance kept between two
objects is the pair margin ``m_ij = min(margin, 0.9 gap_start_ij, 0.9 gap_goal_ij)``:
objects whose start or goal poses sit closer than the margin keep only what their
start and goal allow (down to plain non-overlap when they touch).  Start and goal
states are therefore always valid under the planner rules.

A pair margin below the margin is needed only where the case sets the pair that close:
at the ends of a push.  With ``end_zone_m`` set (the planner rules), a pose of a push
path whose footprint lies more than ``end_zone_m`` from the footprint at both of the
path's ends keeps the full margin from every object (:meth:`CollisionModel.pass_floor`):
a push may start or end beside a neighbour, but does not pass one that close on its way,
where a pushed object lags and turns behind the cups and perception's outline error adds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import affinity

from remp_robot.geometry.footprint import iou, place_polygons, place_vertices
from remp_robot.model.pose import interpolate_path, wrap_angle
from remp_robot.model.scene import Scene

OVERLAP_TOL_M2 = 1e-7  # formats.md: an intersection of 0.1 mm² still counts as touching
CONTAIN_TOL_M = 1e-4  # formats.md: 0.1 mm outside the workspace still counts as inside
PATH_STEP_M = 0.002  # formats.md: push paths are checked every 2 mm ...
PATH_STEP_RAD = math.radians(0.5)  # ... and 0.5 degrees
GOAL_IOU = 0.99  # formats.md: at goal when IoU(placed, goal) >= 0.99


@dataclass(frozen=True)
class Rules:
    """Tolerances of one rule set (see the module docstring)."""

    margin_m: float = 0.0
    contain_tol_m: float = CONTAIN_TOL_M
    overlap_tol_m2: float = OVERLAP_TOL_M2
    step_m: float = PATH_STEP_M
    step_rad: float = PATH_STEP_RAD
    end_zone_m: float | None = None  # None: the pair margins along the whole of a push path

    @staticmethod
    def formats() -> "Rules":
        return Rules()

    @staticmethod
    def planner(margin_m: float, end_zone_m: float | None = None) -> "Rules":
        # A hair inside the format's containment tolerance, so that every planner-valid
        # pose is format-valid after the 1e-6 rounding of written files.
        # Likewise half the format's overlap tolerance, for pairs that keep no margin.
        return Rules(margin_m=margin_m, contain_tol_m=CONTAIN_TOL_M - 2e-6, overlap_tol_m2=0.5 * OVERLAP_TOL_M2,
                     end_zone_m=end_zone_m)


def symmetry_angles(polygon: np.ndarray, min_iou: float = 0.995) -> tuple[float, ...]:
    """Rotations about the footprint's centroid in (0, 2 pi) that map it onto itself.

    Tested for the rotation orders 2..8; ``min_iou`` is stricter than the goal rule
    (0.99) so that an object placed at an equivalent pose is at goal with room to spare.
    """
    base = shapely.Polygon(polygon)
    centre = base.centroid
    found: set[float] = set()
    for order in range(2, 9):
        for k in range(1, order):
            a = round(2 * math.pi * k / order, 12)
            if a in found:
                continue
            rot = affinity.rotate(base, a, origin=centre, use_radians=True)
            if iou(base, rot) >= min_iou:
                found.add(a)
    return tuple(sorted(found))


class CollisionModel:
    """Vectorised validity tests for the objects of one scene.

    States are ``(n, 3)`` arrays of poses in the scene's object order.  No method
    mutates its inputs.
    """

    def __init__(self, scene: Scene, rules: Rules):
        self.scene = scene
        self.rules = rules
        self.n = scene.n
        self.local = [o.polygon for o in scene.objects]
        self.radius = np.array([o.radius for o in scene.objects])
        self.width = scene.workspace.width
        self.depth = scene.workspace.depth
        self._goal_polys = np.array(
            [place_polygons(o.polygon, o.goal[None])[0] for o in scene.objects], dtype=object
        )
        self.pair_margin = self._pair_margins(scene, rules.margin_m)
        self._symmetries: list[tuple[float, ...]] | None = None  # computed on first use
        self._tight: np.ndarray | None = None  # see _tight_rows
        self.centroids = np.array([shapely.Polygon(o.polygon).centroid.coords[0] for o in scene.objects])

    # ------------------------------------------------------------------ set-up
    def _pair_margins(self, scene: Scene, margin: float) -> np.ndarray:
        n = scene.n
        m = np.full((n, n), float(margin))
        np.fill_diagonal(m, 0.0)
        if margin <= 0:
            return np.zeros((n, n))
        start, goal = self.polygons(scene.start_state), self.polygons(scene.goal_state)
        for polys in (start, goal):
            m = np.minimum(m, 0.9 * shapely.distance(polys[:, None], polys[None, :]))
        # Mixed states (one object already at its goal, the other still at its start)
        # must be valid too; pairs whose start and goal overlap can never coexist there.
        cross = shapely.distance(start[:, None], goal[None, :])
        cross = np.minimum(cross, cross.T)
        m = np.where(cross > 0, np.minimum(m, 0.9 * cross), m)
        np.fill_diagonal(m, 0.0)
        return np.maximum(m, 0.0)

    # ------------------------------------------------------------------ basics
    def polygons(self, state: np.ndarray) -> np.ndarray:
        """Placed footprints of every object, ``(n,)`` shapely array."""
        return np.array([place_polygons(self.local[i], state[i][None])[0] for i in range(self.n)], dtype=object)

    def inside(self, i: int, poses: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: object ``i`` at each pose lies inside the workspace.

        A polygon lies in a rectangle exactly when all its vertices do.
        """
        v = place_vertices(self.local[i], np.atleast_2d(poses))
        tol = self.rules.contain_tol_m
        return ((v >= -tol) & (v <= np.array([self.width + tol, self.depth + tol]))).all(axis=(1, 2))

    def pass_floor(self, i: int, poses: np.ndarray, a, b) -> np.ndarray | None:
        """``(k,)``: the least clearance each of ``poses`` of a push of ``i`` from ``a`` to
        ``b`` keeps from every object, on top of the pair margins: the margin where the
        footprint lies more than ``rules.end_zone_m`` from the footprint at both ends, 0
        near them.  ``None`` (no floor) without an end zone, or when no pair margin of
        ``i`` is below the margin.

        How far a pose's footprint lies from an end's is bounded by ``|dxy| + r |dtheta|``
        (``r``: the footprint's radius about its origin), which is what is compared."""
        zone, margin = self.rules.end_zone_m, self.rules.margin_m
        if zone is None or not self._tight_rows()[i]:
            return None
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        r = float(self.radius[i])

        def moved(end) -> np.ndarray:
            end = np.asarray(end, dtype=float)
            return np.hypot(poses[:, 0] - end[0], poses[:, 1] - end[1]) + r * np.abs(wrap_angle(poses[:, 2] - end[2]))

        return np.where(np.minimum(moved(a), moved(b)) > zone, margin, 0.0)

    def _tight_rows(self) -> np.ndarray:
        """``(n,)`` bool: the object has a pair margin below the margin."""
        if self._tight is None:
            low = self.pair_margin < self.rules.margin_m
            np.fill_diagonal(low, False)
            self._tight = low.any(axis=1)
        return self._tight

    def conflicts(self, state: np.ndarray, i: int, poses: np.ndarray, others=None,
                  polys: np.ndarray | None = None, floor_m: np.ndarray | None = None) -> np.ndarray:
        """``(k, n)`` bool: object ``i`` at pose ``k`` conflicts with object ``j`` at ``state[j]``.

        ``others``: indices of the objects to test against (default: all but ``i``).
        ``polys``: the placed footprints of ``state`` if the caller already has them.
        ``floor_m``: ``(k,)`` least clearance per pose above the pair margins (:meth:`pass_floor`).
        """
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        k = len(poses)
        out = np.zeros((k, self.n), dtype=bool)
        js = np.array([j for j in (range(self.n) if others is None else others) if j != i], dtype=int)
        if len(js) == 0 or k == 0:
            return out
        reach = self.radius[i] + self.radius[js] + self.pair_margin[i, js]
        if floor_m is not None:
            reach = np.maximum(reach, self.radius[i] + self.radius[js] + float(np.max(floor_m)))
        d = np.hypot(poses[:, None, 0] - state[None, js, 0], poses[:, None, 1] - state[None, js, 1])
        near_k, near_c = np.nonzero(d < reach[None, :] + 1e-9)
        if len(near_k) == 0:
            return out
        cand = place_polygons(self.local[i], poses)
        if polys is None:
            obst = {int(j): place_polygons(self.local[j], state[j][None])[0] for j in np.unique(js[near_c])}
            other = np.array([obst[int(j)] for j in js[near_c]], dtype=object)
        else:
            other = polys[js[near_c]]
        a = cand[near_k]
        m = self.pair_margin[i, js[near_c]]
        if floor_m is not None:
            m = np.maximum(m, floor_m[near_k])
        hit = np.zeros(len(near_k), dtype=bool)
        pos = m > 0
        if pos.any():
            hit[pos] = shapely.dwithin(a[pos], other[pos], m[pos])
        zero = ~pos
        if zero.any():
            touching = shapely.intersects(a[zero], other[zero])
            idx = np.nonzero(zero)[0][touching]
            if len(idx):
                hit[idx] = shapely.area(shapely.intersection(a[idx], other[idx])) > self.rules.overlap_tol_m2
        out[near_k[hit], js[near_c][hit]] = True
        return out

    def valid_poses(self, state: np.ndarray, i: int, poses: np.ndarray, others=None,
                    polys: np.ndarray | None = None, floor_m: np.ndarray | None = None) -> np.ndarray:
        """``(k,)`` bool: object ``i`` may stand at each pose (inside, no conflict);
        ``floor_m`` as for :meth:`conflicts`."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        ok = self.inside(i, poses)
        if ok.any():
            idx = np.nonzero(ok)[0]
            floor = None if floor_m is None else np.asarray(floor_m, dtype=float)[idx]
            ok[idx] = ~self.conflicts(state, i, poses[idx], others, polys, floor).any(axis=1)
        return ok

    def pose_valid(self, state: np.ndarray, i: int, pose) -> bool:
        return bool(self.valid_poses(state, i, np.asarray(pose, dtype=float)[None])[0])

    def path_valid(self, state: np.ndarray, i: int, path: np.ndarray, polys: np.ndarray | None = None) -> bool:
        """Every pose of a push path, checked at the rule set's resolution, is valid
        (away from its ends with the full margin, :meth:`pass_floor`)."""
        poses = interpolate_path(path, self.rules.step_m, self.rules.step_rad)
        floor = self.pass_floor(i, poses, path[0], path[-1])
        return bool(self.valid_poses(state, i, poses, polys=polys, floor_m=floor).all())

    def path_conflicts(self, state: np.ndarray, i: int, path: np.ndarray) -> set[int]:
        """Objects (and -1 for the table edge) that some pose of a push path hits."""
        poses = interpolate_path(path, self.rules.step_m, self.rules.step_rad)
        floor = self.pass_floor(i, poses, path[0], path[-1])
        hits = set(np.nonzero(self.conflicts(state, i, poses, floor_m=floor).any(axis=0))[0].tolist())
        if not self.inside(i, poses).all():
            hits.add(-1)
        return hits

    def state_conflicts(self, state: np.ndarray) -> list[tuple[int, int]]:
        """Pairs ``(i, j)``, ``i < j``, that conflict in ``state``; ``(i, -1)`` off the table."""
        bad = [(i, -1) for i in range(self.n) if not self.inside(i, state[i][None])[0]]
        polys = self.polygons(state)
        for i in range(self.n):
            c = self.conflicts(state, i, state[i][None], others=range(i + 1, self.n), polys=polys)[0]
            bad.extend((i, int(j)) for j in np.nonzero(c)[0])
        return bad

    def edge_clearance(self, i: int, pose) -> float:
        """Distance from object ``i`` at ``pose`` to the nearest table edge (m, < 0 outside)."""
        v = place_vertices(self.local[i], np.asarray(pose, dtype=float))
        return float(min(v[:, 0].min(), v[:, 1].min(), self.width - v[:, 0].max(), self.depth - v[:, 1].max()))

    def point_checker(self, state: np.ndarray, i: int, polys: np.ndarray | None = None,
                      edge_margin_m: float = 0.0, ends: tuple | None = None):
        """A fast scalar test ``f(x, y, theta) -> bool`` for object ``i`` among ``state``.

        ``edge_margin_m`` keeps that much extra distance from the table edges (a coarse
        motion check sampling the path may otherwise graze past them between samples).
        ``ends``: the start and goal poses of the push being planned; away from them a
        pose keeps the full margin (:meth:`pass_floor`).

        For callers that test one pose at a time (OMPL's validity callback): the other
        footprints are merged per pair margin into prepared geometries once, and one
        polygon template gets new coordinates for every call (~15 µs a call).
        Same answers as :meth:`valid_poses`.
        """
        polys = self.polygons(state) if polys is None else polys
        others = [j for j in range(self.n) if j != i]
        r_i = float(self.radius[i])

        def obstacles(floor: float):
            """The others merged per margin (prepared), and their bounding circles
            ``(x_j, y_j, squared reach)``, with every margin at least ``floor``."""
            groups: dict[float, list[int]] = {}
            for j in others:
                groups.setdefault(max(float(self.pair_margin[i, j]), floor), []).append(j)
            merged = []
            for margin, js in groups.items():
                g = shapely.union_all(polys[js]) if len(js) > 1 else polys[js[0]]
                shapely.prepare(g)
                merged.append((margin, g, js))
            circles = [(float(state[j, 0]), float(state[j, 1]),
                        (r_i + float(self.radius[j]) + max(float(self.pair_margin[i, j]), floor) + 1e-9) ** 2)
                       for j in others]
            return merged, circles

        near_ends = obstacles(0.0)
        zone = self.rules.end_zone_m
        if ends is not None and zone is not None and self._tight_rows()[i]:
            away = obstacles(self.rules.margin_m)
            (ax, ay, at), (bx, by, bt) = (tuple(float(v) for v in e) for e in ends)
        else:
            away = None
        ring = np.vstack([self.local[i], self.local[i][:1]])
        lx, ly = ring[:, 0].copy(), ring[:, 1].copy()
        template = shapely.Polygon(ring)
        coords = np.empty((len(ring), 2))
        tol = self.rules.contain_tol_m - edge_margin_m
        overlap_tol = self.rules.overlap_tol_m2
        lo_x, lo_y, hi_x, hi_y = -tol, -tol, self.width + tol, self.depth + tol

        def valid(x: float, y: float, theta: float) -> bool:
            merged, circles = near_ends
            if away is not None and \
                    math.hypot(x - ax, y - ay) + r_i * abs(math.remainder(theta - at, 2 * math.pi)) > zone and \
                    math.hypot(x - bx, y - by) + r_i * abs(math.remainder(theta - bt, 2 * math.pi)) > zone:
                merged, circles = away
            c, s = math.cos(theta), math.sin(theta)
            np.multiply(lx, c, out=coords[:, 0])
            coords[:, 0] -= ly * s
            coords[:, 0] += x
            np.multiply(lx, s, out=coords[:, 1])
            coords[:, 1] += ly * c
            coords[:, 1] += y
            if not (lo_x <= x - r_i and x + r_i <= hi_x and lo_y <= y - r_i and y + r_i <= hi_y):
                if coords[:, 0].min() < lo_x or coords[:, 1].min() < lo_y or \
                        coords[:, 0].max() > hi_x or coords[:, 1].max() > hi_y:
                    return False
            for cx, cy, reach2 in circles:
                if (x - cx) ** 2 + (y - cy) ** 2 < reach2:
                    break
            else:
                return True  # no other object within reach of the bounding circles
            moving = shapely.set_coordinates(template, coords)
            for margin, g, js in merged:
                if margin > 0:
                    if shapely.dwithin(g, moving, margin):
                        return False
                elif g.intersects(moving):
                    # touching is allowed: overlap means area above the tolerance, per object
                    for j in js:
                        if polys[j].intersects(moving) and polys[j].intersection(moving).area > overlap_tol:
                            return False
            return True

        return valid

    # ------------------------------------------------------------------ goals
    def at_goal(self, i: int, pose) -> bool:
        """Object ``i`` at ``pose`` covers its goal footprint with IoU >= 0.99."""
        g = self.scene.objects[i].goal
        dx, dy = float(pose[0]) - g[0], float(pose[1]) - g[1]
        # IoU >= 0.99 needs the footprints' centroids close (origins may differ for a
        # symmetric footprint turned about its centroid).
        cx, cy = self.centroids[i]
        t0, t1 = float(pose[2]), float(g[2])
        ex = dx + (math.cos(t0) - math.cos(t1)) * cx - (math.sin(t0) - math.sin(t1)) * cy
        ey = dy + (math.sin(t0) - math.sin(t1)) * cx + (math.cos(t0) - math.cos(t1)) * cy
        if ex * ex + ey * ey > (0.5 * self.radius[i]) ** 2:
            return False
        if abs(dx) < 1e-9 and abs(dy) < 1e-9 and abs(math.remainder(float(pose[2]) - g[2], 2 * math.pi)) < 1e-9:
            return True
        p = place_polygons(self.local[i], np.asarray(pose, dtype=float)[None])[0]
        return bool(iou(p, self._goal_polys[i]) >= GOAL_IOU)

    @property
    def symmetries(self) -> list[tuple[float, ...]]:
        """Rotational symmetries of every footprint (see :func:`symmetry_angles`)."""
        if self._symmetries is None:
            self._symmetries = [symmetry_angles(o.polygon) for o in self.scene.objects]
        return self._symmetries

    def goal_options(self, i: int) -> np.ndarray:
        """``(k, 3)``: the goal pose and its equivalents under the footprint's symmetry.

        A rectangle turned by pi covers its goal footprint exactly, and so counts as at
        goal under the IoU rule; moving it there may need far less rotation.
        """
        g = self.scene.objects[i].goal
        c = self.centroids[i]
        out = []
        for a in (0.0, *self.symmetries[i]):
            # turning by a about the centroid: the frame origin moves by R(g)(c - R(a) c)
            ca, sa = math.cos(a), math.sin(a)
            d = c - np.array([ca * c[0] - sa * c[1], sa * c[0] + ca * c[1]])
            cg, sg = math.cos(g[2]), math.sin(g[2])
            out.append([g[0] + cg * d[0] - sg * d[1], g[1] + sg * d[0] + cg * d[1], g[2] + a])
        return np.array(out)

    def nearest_goal(self, i: int, pose) -> np.ndarray:
        """The equivalent goal pose needing the least rotation from ``pose``."""
        opts = self.goal_options(i)
        turn = np.abs(wrap_angle(opts[:, 2] - float(pose[2])))
        best = opts[int(np.argmin(turn))].copy()
        best[2] = float(pose[2]) + math.remainder(best[2] - float(pose[2]), 2 * math.pi)
        return best

    def at_goal_mask(self, state: np.ndarray) -> np.ndarray:
        return np.array([self.at_goal(i, state[i]) for i in range(self.n)], dtype=bool)

    def goal_blockers(self, state: np.ndarray, i: int) -> list[int]:
        """Objects that, where they stand in ``state``, keep ``i`` off its goal pose."""
        g = self.scene.objects[i].goal
        return np.nonzero(self.conflicts(state, i, g[None])[0])[0].tolist()
