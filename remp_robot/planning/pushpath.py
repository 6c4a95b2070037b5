"""Collision-free push paths in SE(2) with OMPL (PyPI ``ompl`` 2.x bindings).

A push drags an object on the table, so every pose on its path must be valid.  The
planner first tries the straight segment (checked densely, vectorised, a coarse
subsample first); otherwise it runs OMPL's RRT-Connect with a hard time bound, guided by
the object's configuration-space map (:mod:`remp_robot.planning.cspace`): a target the
map proves unreachable is answered at once ("unreachable"), and poses in blocked cells
are rejected without the exact checker.  The map is built when a short first
RRT-Connect try fails (or at once when it is already cached for the state), so quick
queries pay nothing for it.  The *executed* path of a plan is
re-planned with an asymptotically optimal planner (AORRTC by default; the 2.x wheel has
no LazyRRT binding) and then shortened by OMPL's path simplifier.  Every OMPL result is
verified densely at the format's resolution (2 mm / 0.5°) with the planner margin
before it is returned, so a coarse motion check can never let a graze through.

Every time bound here is counted in the planner's clock (``planning.clock``,
:mod:`remp_robot.planning.clock`): under ``cpu`` OMPL is stopped by a termination
condition (``ob.PlannerTerminationCondition`` from a Python callable) that counts the
query's validity checks (``push_path.checks_per_s`` for each second of its bound), so a
loaded machine neither cuts a query short nor changes its answer.

OMPL's global RNG is reseeded before each call from a seed the caller draws from its
own generator, so a run is reproducible for a given seed.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import shapely
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from remp_robot.config import PushPathConfig
from remp_robot.geometry.collision import CollisionModel
from remp_robot.geometry.footprint import place_polygons
from remp_robot.model.pose import angle_diff, interpolate_segment, split_half_turns, straight_path, wrap_angle
from remp_robot.planning.clock import ClockKind, cpu_time
from remp_robot.planning.cspace import CSpaceMaps

log = logging.getLogger(__name__)
ou.setLogLevel(ou.LOG_NONE)  # OMPL's own messages (e.g. on reseeding) are not errors for us

EDGE_MARGIN_M = 0.002
FIRST_TRY_S = 0.03  # RRT-Connect's quick first try before the map is consulted
CPU_BACKSTOP = 4.0  # a query bounded by its checks still ends at this many times its seconds of CPU
COARSE_STRIDE = 8  # straight pushes: every 8th pose is checked before all of them
_OPTIMIZERS = {
    "rrtstar": og.RRTstar,
    "informed_rrtstar": og.InformedRRTstar,
    "aorrtc": og.AORRTC,
    "bitstar": og.BITstar,
}


@dataclass(frozen=True)
class PushResult:
    """A push path (``(k, 3)`` poses, or ``None``) and how it was found."""

    path: np.ndarray | None
    how: str  # "straight", "rrtconnect", "optimised", "no_path", "unreachable", "crowded_end"
    time_s: float

    @property
    def ok(self) -> bool:
        return self.path is not None


class PushPathPlanner:
    """Plans push paths for the objects of one scene (one :class:`CollisionModel`)."""

    def __init__(self, model: CollisionModel, cfg: PushPathConfig, clock: ClockKind | str = ClockKind.CPU):
        self.model = model
        self.cfg = cfg
        self.clock = ClockKind(clock)
        self._now = cpu_time if self.clock is ClockKind.CPU else time.perf_counter
        self.calls = 0
        self.ompl_calls = 0
        self.checks = 0  # OMPL validity checks made so far (all queries)
        self.sure_checks = 0  # of those, answered by a map's surely valid cell
        self.maps = CSpaceMaps(model)
        # pairs the case sets closer than the end clearance (see ends_clear): fixed per scene
        self._tight = model.pair_margin < cfg.end_clearance_m
        np.fill_diagonal(self._tight, False)
        self.answers: dict[str, int] = {}  # how queries were answered (for profiling)

    # ---------------------------------------------------------------- helpers
    def straight_valid(self, state: np.ndarray, i: int, a: np.ndarray, b: np.ndarray,
                       polys: np.ndarray | None = None) -> bool:
        """Every pose of the straight push from ``a`` to ``b`` is valid (checked densely).

        Poses in blocked cells of a cached map, then a coarse subsample, reject most
        invalid segments before the dense check (:meth:`straight_valid_many` with one target)."""
        return bool(self.straight_valid_many(state, i, a, np.asarray(b, dtype=float)[None], polys)[0])

    def ends_clear(self, state: np.ndarray, i: int, targets: np.ndarray,
                   polys: np.ndarray | None = None) -> np.ndarray:
        """``(k,)`` bool: object ``i`` may end a move at each of ``targets`` as far as the
        pushes around it go.  Closer than ``end_clearance_m`` to an object of a pair the
        case sets closer than that (the pair's planner margin is smaller), a move ends only
        where no push will then pass that close: a push of ``i`` only onto its goal beside
        an object at its own goal, and any move beside a push object only once that object
        is at its goal (it is pushed away from there otherwise).

        Perception's outlines are off by up to about this much, and a pushed object lags
        and turns a little behind the cups: a push that ends, or starts, that close to a
        neighbour can slide into it and drag it along."""
        targets = np.atleast_2d(np.asarray(targets, dtype=float))
        ok = np.ones(len(targets), dtype=bool)
        c, m = self.cfg.end_clearance_m, self.model
        tight = np.flatnonzero(self._tight[i])
        if len(tight) == 0 or len(targets) == 0:
            return ok
        pushed = m.scene.pushed_mask
        polys = m.polygons(state) if polys is None else polys
        ends = place_polygons(m.local[i], targets)
        i_at_goal: np.ndarray | None = None
        for j in tight:
            near = shapely.dwithin(ends, polys[j], c)
            if not near.any():
                continue
            j_at_goal = m.at_goal(j, state[j])
            if pushed[j] and not j_at_goal:
                ok &= ~near
            elif pushed[i]:
                if j_at_goal:
                    if i_at_goal is None:
                        i_at_goal = np.array([m.at_goal(i, t) for t in targets], dtype=bool)
                    near &= ~i_at_goal
                ok &= ~near
        return ok

    def straight_valid_many(self, state: np.ndarray, i: int, a: np.ndarray, targets: np.ndarray,
                            polys: np.ndarray | None = None) -> np.ndarray:
        """``(k,)`` bool: :meth:`straight_valid` from ``a`` to each of ``targets``.

        The same answers, checked together: one coarse batch for all segments, then one
        dense batch for the segments that passed it (a handful of calls into the exact
        checker instead of one or two per segment).  A target whose end is too close to a
        neighbour (:meth:`ends_clear`) is not valid either."""
        targets = np.atleast_2d(np.asarray(targets, dtype=float))
        k = len(targets)
        alive = np.ones(k, dtype=bool)
        if k == 0:
            return alive
        m = self.model
        polys = m.polygons(state) if polys is None else polys
        alive &= self.ends_clear(state, i, targets, polys)
        segs = [interpolate_segment(a, b, m.rules.step_m, m.rules.step_rad, include_start=True) for b in targets]
        omap = self.maps.cached(state, i)
        if omap is not None:
            alive &= np.array([not omap.blocked_many(p).any() for p in segs], dtype=bool)
        for coarse in (True, False):
            idx = [t for t in range(k) if alive[t] and (not coarse or len(segs[t]) > 2 * COARSE_STRIDE)]
            if not idx:
                continue
            parts = [segs[t][COARSE_STRIDE // 2::COARSE_STRIDE] if coarse else segs[t] for t in idx]
            floors = [m.pass_floor(i, p, a, targets[t]) for p, t in zip(parts, idx)]
            floor = None if floors[0] is None else np.concatenate(floors)  # all or none: one object
            ok = m.valid_poses(state, i, np.concatenate(parts), polys=polys, floor_m=floor)
            ends = np.cumsum([len(p) for p in parts])
            for t, o in zip(idx, np.split(ok, ends[:-1])):
                alive[t] = bool(o.all())
        return alive

    def _setup(self, state: np.ndarray, i: int, start: np.ndarray, goal: np.ndarray, polys: np.ndarray,
               fine: bool = False):
        m = self.model
        space = ob.SE2StateSpace()
        bounds = ob.RealVectorBounds(2)
        bounds.setLow(0, 0.0)
        bounds.setHigh(0, m.width)
        bounds.setLow(1, 0.0)
        bounds.setHigh(1, m.depth)
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        # Keep a little from the table edges during the coarse search (the edges have no
        # margin), but never more than start and goal themselves have.
        edge = max(0.0, min(EDGE_MARGIN_M, 0.9 * m.edge_clearance(i, start), 0.9 * m.edge_clearance(i, goal)))
        check = m.point_checker(state, i, polys, edge_margin_m=edge, ends=(start, goal))
        omap = self.maps.cached(state, i)
        blocked = omap.blocked if omap is not None else None
        sure = omap.surely_valid if omap is not None else None

        def valid(s) -> bool:
            x, y, t = s.getX(), s.getY(), s.getYaw()
            if blocked is not None and blocked(x, y, t):
                return False
            self.checks += 1  # the work counter that bounds OMPL under the cpu clock (_bound)
            if sure is not None and sure(x, y, t):  # the exact checker's answer, known
                self.sure_checks += 1
                return True
            return check(x, y, t)

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        resolution = self.cfg.resolution_m / (4.0 if fine else 1.0)
        si.setStateValidityCheckingResolution(min(0.5, resolution / space.getMaximumExtent()))
        s0 = space.allocState()
        s0.setX(float(start[0])); s0.setY(float(start[1])); s0.setYaw(float(wrap_angle(start[2])))
        s1 = space.allocState()
        s1.setX(float(goal[0])); s1.setY(float(goal[1])); s1.setYaw(float(wrap_angle(goal[2])))
        ss.setStartAndGoalStates(s0, s1)
        return ss, si

    @staticmethod
    def _extract(ss, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        p = ss.getSolutionPath()
        pts = np.array([[p.getState(k).getX(), p.getState(k).getY(), p.getState(k).getYaw()]
                        for k in range(p.getStateCount())])
        # Exact end poses, and angles unwrapped so each segment takes the shorter arc.
        pts[0] = start
        pts[-1, :2] = goal[:2]
        for k in range(1, len(pts)):
            pts[k, 2] = pts[k - 1, 2] + float(angle_diff(pts[k - 1, 2], pts[k, 2]))
        pts[-1, 2] = pts[-2, 2] + float(angle_diff(pts[-2, 2], goal[2]))
        return split_half_turns(pts)

    def _verified(self, state, i, path, polys) -> bool:
        return self.model.path_valid(state, i, path, polys=polys)

    # ---------------------------------------------------------------- planning
    def plan(self, state: np.ndarray, i: int, goal: np.ndarray, time_s: float, seed: int,
             refine: bool = False) -> PushResult:
        """A valid push path for object ``i`` from ``state[i]`` to ``goal``, within ``time_s``.

        ``refine``: spend ``execute_time_s`` on a shorter path (for the executed plan)."""
        t0 = start_t = self._now()
        self.calls += 1
        start = np.asarray(state[i], dtype=float)
        goal = np.asarray(goal, dtype=float)
        m = self.model
        polys = m.polygons(state)
        if not (m.valid_poses(state, i, goal[None], polys=polys)[0] and m.valid_poses(state, i, start[None], polys=polys)[0]):
            return self._answer("no_path", t0)
        if not self.ends_clear(state, i, goal, polys)[0]:
            return self._answer("crowded_end", t0)
        if self.cfg.try_straight_first and self.straight_valid(state, i, start, goal, polys):
            self.answers["straight"] = self.answers.get("straight", 0) + 1
            return PushResult(straight_path(start, goal), "straight", self._now() - t0)
        self.ompl_calls += 1
        path = None
        omap = self.maps.cached(state, i)
        if omap is not None and not omap.reachable(start, goal):
            return self._answer("unreachable", t0)
        # First a short try: quick queries need no map.  The full try repeats it with the
        # same seed (the map only rejects poses the exact checker would reject too, so
        # the same tree grows): the path does not depend on whether the short try was cut.
        quick = omap is None
        fine = False
        while True:
            left = time_s - (self._now() - t0)
            if left <= 1e-3:
                break
            path = self._rrt_connect(state, i, start, goal, polys, min(FIRST_TRY_S, left) if quick else left,
                                     seed + int(fine), fine, simplify_s=min(0.05, 0.25 * time_s))
            if path is not None:
                if self._verified(state, i, path, polys):
                    break
                log.debug("push path for %s failed dense verification", m.scene.ids[i])
                path = None
                if fine:
                    break
                fine = True  # a rare graze between coarse checks: retry finer once
                continue
            if not quick:
                break  # a full try found nothing
            quick = False
            if time_s - (self._now() - t0) <= FIRST_TRY_S:
                break
            tic = self._now()
            omap = self.maps.get(state, i, polys)  # the quick try failed: ask the map
            if not omap.reachable(start, goal):
                return self._answer("unreachable", t0)
            t0 += self._now() - tic  # building the map (once per state) is not search time
        if path is None:
            return self._answer("no_path", t0)
        how = "rrtconnect"
        self.answers[how] = self.answers.get(how, 0) + 1
        t0 = start_t
        if refine:
            better = self._optimise(state, i, start, goal, polys, seed)
            if better is not None and _length(better) <= _length(path):
                path, how = better, "optimised"
        return PushResult(path, how, self._now() - t0)

    def _bound(self, time_s: float):
        """What OMPL's ``solve`` and ``simplifySolution`` take for ``time_s`` seconds of this
        planner's clock: the seconds themselves (wall), or (cpu) a termination condition
        that counts validity checks, ``push_path.checks_per_s`` for each second, and
        stops at ``CPU_BACKSTOP`` times the seconds of this process's CPU clock.

        Counting work, not CPU seconds, makes a query's answer a function of its seed:
        the CPU time of the same work varies by a tenth on a shared machine, which moved
        where an anytime planner (AORRTC, the simplifier) or a query near its bound
        stopped, so a seed did not give the same plan under load."""
        if self.clock is ClockKind.WALL:
            return time_s
        checks = self.checks + time_s * self.cfg.checks_per_s
        end = cpu_time() + CPU_BACKSTOP * time_s
        return ob.PlannerTerminationCondition(lambda: self.checks >= checks or cpu_time() >= end)

    def _answer(self, how: str, t0: float) -> PushResult:
        self.answers[how] = self.answers.get(how, 0) + 1
        return PushResult(None, how, self._now() - t0)

    def _rrt_connect(self, state, i, start, goal, polys, time_s: float, seed: int, fine: bool,
                     simplify_s: float):
        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)
        ss, si = self._setup(state, i, start, goal, polys, fine)
        planner = og.RRTConnect(si)
        planner.setRange(self.cfg.range_m)
        ss.setPlanner(planner)
        ss.solve(self._bound(max(1e-3, float(time_s))))
        if not ss.haveExactSolutionPath():
            return None
        ss.simplifySolution(self._bound(simplify_s))
        return self._extract(ss, start, goal)

    def _optimise(self, state, i, start, goal, polys, seed) -> np.ndarray | None:
        ou.RNG.setSeed(int(seed * 7 + 3) % (2**31 - 1) + 1)  # before any planner object exists
        ss, si = self._setup(state, i, start, goal, polys)
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        planner = _OPTIMIZERS[self.cfg.execute_planner](si)
        if hasattr(planner, "setRange"):
            planner.setRange(self.cfg.range_m)
        ss.setPlanner(planner)
        ss.solve(self._bound(self.cfg.execute_time_s))
        if not ss.haveExactSolutionPath():
            return None
        if self.cfg.simplify_time_s > 0:
            ss.simplifySolution(self._bound(self.cfg.simplify_time_s))
        path = self._extract(ss, start, goal)
        return path if self._verified(state, i, path, polys) else None

    def optimise(self, state: np.ndarray, i: int, goal: np.ndarray, seed: int) -> np.ndarray | None:
        """A short valid push path for the executed plan (optimising planner + simplifier),
        or ``None``; takes about ``execute_time_s + simplify_time_s``."""
        start = np.asarray(state[i], dtype=float)
        return self._optimise(state, i, start, np.asarray(goal, dtype=float), self.model.polygons(state), seed)


def _length(path: np.ndarray) -> float:
    """Path length with rotation weighted as in the action cost (m)."""
    d = np.hypot(*np.diff(path[:, :2], axis=0).T).sum()
    return float(d + 0.05 * np.abs(angle_diff(path[:-1, 2], path[1:, 2])).sum())

