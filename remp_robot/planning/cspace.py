"""Configuration-space maps of one object among the others: push feasibility in milliseconds.

For object ``i`` in a state, the SE(2) poses of ``i`` are discretised into cells of
``res`` metres and ``bins`` heading bins, and OpenCV correlates the others' rasterised
footprints with ``i``'s footprint per heading bin.  The map is conservative: a cell is
*blocked* only when every pose in it overlaps another object (by more than the
formats' tolerance, or comes closer to it than the planner's pair margin) or leaves the
table.  The footprint used is the intersection of its rotations over the bin, shrunk by
the cell's half-diagonal, and pixels are tested exactly at their centres; so

* a valid pose never lies in a blocked cell (OMPL's validity checks can reject a pose in
  a blocked cell at once, without the exact checker), and an invalid one never in a
  *surely valid* cell (one whose footprint reach over the cell and the heading bin, grown
  by the pair margins, meets no other object and keeps 2 mm from the table's edges: those
  checks accept at once), and
* a continuous valid push path crosses only free cells, each next to the last
  (26-neighbourhood, headings wrapping), so when the start and goal cells lie in
  different connected components of the free cells, **no push path exists** that keeps
  the planner's rules (the formats' rules plus its clearance margin), which every path
  the planner returns must keep.  A "no path" answer from the map is never wrong;
  "maybe" goes on to RRT-Connect.

Components are labelled with ``scipy.ndimage.label``; the heading wrap is closed with
``scipy.sparse.csgraph.connected_components``.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import cv2
import numpy as np
import shapely
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from shapely import affinity

from remp_robot.geometry.collision import CollisionModel

RES_M = 0.005  # cell size
BINS = 36  # heading bins (10 deg)
SUBSAMPLES = 5  # rotations per bin whose intersection / union stands for the bin
DEPTH_M = 5e-4  # a blocked cell's overlap is at least this deep (area >> the formats' 0.1 mm^2)
CACHE = 96  # maps kept per process (state x object)
SURE_EDGE_M = 0.002  # surely valid cells keep this from the table's edges (the push planner's widest edge margin)


@dataclass(frozen=True)
class Grid:
    """Cells of one object's map: position cell (r, c) is at (x0 + c res, y0 + r res)."""

    res: float
    bins: int
    x0: float
    y0: float
    nx: int
    ny: int

    def cell(self, x: float, y: float, theta: float) -> tuple[int, int, int] | None:
        c = int(round((x - self.x0) / self.res))
        r = int(round((y - self.y0) / self.res))
        if not (0 <= c < self.nx and 0 <= r < self.ny):
            return None
        k = int(round(theta * self.bins / (2 * math.pi))) % self.bins
        return k, r, c


class ObjectKernels:
    """Per heading bin, object ``i``'s footprint as a correlation kernel (state-independent).

    Kernel pixel ``u`` (offset from the object's origin) is set when the disk of the
    cell's half-diagonal plus ``DEPTH_M`` around ``u`` lies inside the footprint at every
    heading of the bin (tested exactly on the pixel centres with shapely)."""

    def __init__(self, local: np.ndarray, res: float, bins: int):
        self.res, self.bins = res, bins
        poly = shapely.Polygon(local)
        self.radius = float(np.hypot(local[:, 0], local[:, 1]).max())
        h = math.pi / bins
        drift = self.radius * h / (SUBSAMPLES - 1)  # a point's travel between sub-rotations / 2
        shrink = drift + res * math.sqrt(0.5) + DEPTH_M
        half = int(math.ceil((self.radius + drift) / res)) + 3  # the reach kernels' rim too
        self.half = half  # kernels are (2 half + 1)^2, anchored at the centre
        g = (np.arange(2 * half + 1) - half) * res
        gx, gy = np.meshgrid(g, g)  # rows = y, columns = x
        self.kernels = []
        self.reach = []  # per bin: the footprint's reach over a cell, for the surely valid cells
        for k in range(bins):
            t0 = k * 2 * h
            rots = [affinity.rotate(poly, t0 + t, origin=(0, 0), use_radians=True)
                    for t in np.linspace(-h, h, SUBSAMPLES)]
            core = shapely.intersection_all(rots).buffer(-shrink)
            ker = shapely.contains_xy(core, gx, gy) if not core.is_empty else np.zeros(gx.shape, bool)
            self.kernels.append(ker.astype(np.float32))
            # every point the footprint can cover from a pose of the cell and the bin lies
            # within half a pixel's diagonal of a set pixel of this kernel
            hull = shapely.union_all(rots).buffer(drift + 2 * res * math.sqrt(0.5))
            self.reach.append(shapely.contains_xy(hull, gx, gy).astype(np.float32))


class ObjectMap:
    """The map of one object in one state (see the module docstring)."""

    def __init__(self, grid: Grid, labels: np.ndarray, sure: np.ndarray):
        self.grid = grid
        self.labels = labels  # (bins, ny, nx) int32: component of a free cell, -1 blocked
        self.sure = sure  # (bins, ny, nx) bool: every pose of the cell is valid

    def surely_valid(self, x: float, y: float, theta: float) -> bool:
        """True only when the pose is surely valid (then the exact checker would say so)."""
        cell = self.grid.cell(x, y, theta)
        return cell is not None and bool(self.sure[cell])

    def reachable(self, start, goal) -> bool:
        """False only when no push path from ``start`` to ``goal`` can exist."""
        a = self.grid.cell(float(start[0]), float(start[1]), float(start[2]))
        b = self.grid.cell(float(goal[0]), float(goal[1]), float(goal[2]))
        if a is None or b is None:
            return True
        la, lb = int(self.labels[a]), int(self.labels[b])
        if la < 0 or lb < 0:  # a valid pose is never blocked; numerics: do not conclude
            return True
        return la == lb

    def blocked(self, x: float, y: float, theta: float) -> bool:
        """True only when the pose is surely invalid."""
        cell = self.grid.cell(x, y, theta)
        if cell is None:  # the origin farther off the table than the footprint reaches
            return True
        return self.labels[cell] < 0

    def blocked_many(self, poses: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: :meth:`blocked` for many poses."""
        g = self.grid
        poses = np.atleast_2d(poses)
        c = np.rint((poses[:, 0] - g.x0) / g.res).astype(np.int64)
        r = np.rint((poses[:, 1] - g.y0) / g.res).astype(np.int64)
        k = np.rint(poses[:, 2] * g.bins / (2 * math.pi)).astype(np.int64) % g.bins
        out = np.ones(len(poses), bool)
        inside = (c >= 0) & (c < g.nx) & (r >= 0) & (r < g.ny)
        out[inside] = self.labels[k[inside], r[inside], c[inside]] < 0
        return out


class CSpaceMaps:
    """Maps of the objects of one scene, built on demand and cached per state."""

    def __init__(self, model: CollisionModel, res: float = RES_M, bins: int = BINS, sure: bool = True):
        """``sure``: whether the maps mark their surely valid cells (about a third of a
        map's cost; a caller that only asks :meth:`ObjectMap.reachable` does without)."""
        self.model = model
        self.res, self.bins = res, bins
        self.with_sure = sure
        self._kernels: dict[int, ObjectKernels] = {}
        self._cache: OrderedDict = OrderedDict()
        self.built = 0

    def kernels(self, i: int) -> ObjectKernels:
        if i not in self._kernels:
            self._kernels[i] = ObjectKernels(self.model.local[i], self.res, self.bins)
        return self._kernels[i]

    @staticmethod
    def key(state: np.ndarray, i: int) -> tuple:
        others = np.delete(np.round(np.asarray(state, dtype=float), 6), i, axis=0)
        return (i, others.tobytes())

    def cached(self, state: np.ndarray, i: int) -> ObjectMap | None:
        """The map of ``i`` in ``state`` if it was built already, else ``None``."""
        return self._cache.get(self.key(state, i))

    def get(self, state: np.ndarray, i: int, polys: np.ndarray | None = None) -> ObjectMap:
        key = self.key(state, i)
        m = self._cache.get(key)
        if m is not None:
            self._cache.move_to_end(key)
            return m
        m = self._build(state, i, polys)
        self._cache[key] = m
        if len(self._cache) > CACHE:
            self._cache.popitem(last=False)
        return m

    def _build(self, state: np.ndarray, i: int, polys) -> ObjectMap:
        self.built += 1
        model, res = self.model, self.res
        ker = self.kernels(i)
        pad = ker.radius + 2 * res
        x0 = y0 = -pad
        nx = int(math.ceil((model.width + 2 * pad) / res)) + 1
        ny = int(math.ceil((model.depth + 2 * pad) / res)) + 1
        grid = Grid(res, self.bins, x0, y0, nx, ny)
        polys = model.polygons(state) if polys is None else polys
        xs = x0 + np.arange(nx) * res
        ys = y0 + np.arange(ny) * res
        # Obstacles: pixel centres within (pair margin - DEPTH_M) of another object (inside
        # it by DEPTH_M where the pair keeps no margin), tested exactly; and the table's
        # outside (pixel centres strictly outside).
        obst = _pixels_near_others(model, i, polys, xs, ys, -DEPTH_M)
        obst[:, (xs < -2e-4) | (xs > model.width + 2e-4)] = True
        obst[(ys < -2e-4) | (ys > model.depth + 2e-4), :] = True
        fo = obst.astype(np.float32)
        near = _near_obstacles(model, i, polys, xs, ys).astype(np.float32) if self.with_sure else None
        h = ker.half
        blocked = np.empty((self.bins, ny, nx), bool)
        sure = np.zeros((self.bins, ny, nx), bool)
        for k in range(self.bins):
            # correlation: dst(r, c) = sum_ab K(a, b) O(r + a - h, c + b - h)
            blocked[k] = cv2.filter2D(fo, -1, ker.kernels[k], anchor=(h, h), borderType=cv2.BORDER_CONSTANT) > 0.5
            if near is not None:
                sure[k] = cv2.filter2D(near, -1, ker.reach[k], anchor=(h, h), borderType=cv2.BORDER_CONSTANT) < 0.5
        return ObjectMap(grid, _components(~blocked), sure & ~blocked)


def _pixels_near_others(model: CollisionModel, i: int, polys, xs: np.ndarray, ys: np.ndarray,
                        extra_m: float, floor_m: float = 0.0) -> np.ndarray:
    """``(ny, nx)`` bool: pixel centres within each other object's pair margin (at least
    ``floor_m``) plus ``extra_m`` of it (tested exactly, only inside the object's bounds)."""
    res = float(xs[1] - xs[0])
    out = np.zeros((len(ys), len(xs)), bool)
    for j in range(model.n):
        if j == i:
            continue
        g = polys[j].buffer(max(float(model.pair_margin[i, j]), floor_m) + extra_m)
        if g.is_empty:
            continue
        bx0, by0, bx1, by1 = g.bounds
        c0, c1 = max(0, int(math.floor((bx0 - xs[0]) / res))), min(len(xs), int(math.ceil((bx1 - xs[0]) / res)) + 1)
        r0, r1 = max(0, int(math.floor((by0 - ys[0]) / res))), min(len(ys), int(math.ceil((by1 - ys[0]) / res)) + 1)
        if c0 >= c1 or r0 >= r1:
            continue
        gx, gy = np.meshgrid(xs[c0:c1], ys[r0:r1])
        out[r0:r1, c0:c1] |= shapely.contains_xy(g, gx, gy)
    return out


def _near_obstacles(model: CollisionModel, i: int, polys, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """``(ny, nx)`` bool: pixels whose square may hold a point that comes within the pair
    margin of another object, or within ``SURE_EDGE_M`` of the table's edge (their centres
    within half a pixel's diagonal of those).  A cell whose footprint reach (an
    :class:`ObjectKernels` reach kernel) meets none of them is valid at every pose.  With
    an end zone (``rules.end_zone_m``) the pair margins count as at least the margin, so
    that a surely valid pose is valid on every part of a push path
    (:meth:`CollisionModel.pass_floor`)."""
    half_diag = float(xs[1] - xs[0]) * math.sqrt(0.5)
    floor = model.rules.margin_m if model.rules.end_zone_m is not None else 0.0
    near = _pixels_near_others(model, i, polys, xs, ys, half_diag, floor)
    edge = SURE_EDGE_M + half_diag
    near[:, (xs < edge) | (xs > model.width - edge)] = True
    near[(ys < edge) | (ys > model.depth - edge), :] = True
    return near


def _components(free: np.ndarray) -> np.ndarray:
    """Labels of the 26-connected components of ``free`` (bins, ny, nx), headings wrapping; -1 = blocked."""
    bins = free.shape[0]
    wrapped = np.concatenate([free, free[:1]], axis=0)
    lab, n = ndimage.label(wrapped, structure=np.ones((3, 3, 3), bool))
    a, b = lab[0][free[0]], lab[bins][free[0]]  # plane `bins` is plane 0 again
    graph = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(n + 1, n + 1))
    _, comp = connected_components(graph, directed=False)
    out = comp[lab[:bins]].astype(np.int32)
    out[~free] = -1
    return out
