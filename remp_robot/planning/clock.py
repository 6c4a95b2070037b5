"""The clock that planning budgets are counted in (``planning.clock``).

* ``cpu`` (default): CPU seconds of the process that checks the bound
  (:func:`time.process_time`, read as :data:`cpu_time`); every worker counts its own.  A search gets the same
  amount of computation whatever else the machine runs, so a seed gives the same plan
  on a loaded machine as on an idle one (up to where a bound falls).
* ``wall``: elapsed seconds (:func:`time.monotonic`), as the paper's planners ran.

What is counted in the chosen clock: the per-decision budget (``planning.budget_s``),
PMMR's warm start, rollout bounds, every push-path query (OMPL's RRT-Connect is stopped
by a termination condition that reads this clock) and HBFS's way-back checks.  The
whole-run safety limit ``planning.time_limit_s`` is always wall-clock: it bounds a run
for the person waiting on it; a :class:`Budget` carries it as ``wall_end``.

A :class:`Budget` can cross processes (it pickles): its CPU part is counted from when
the receiving process :meth:`Budget.start`\\ s it, its wall part is an absolute
``time.time()``.
"""
from __future__ import annotations

import contextlib
import enum
import functools
import math
import time
from dataclasses import dataclass

if hasattr(time, "clock_gettime") and hasattr(time, "CLOCK_PROCESS_CPUTIME_ID"):
    # The clock of cpu_time() on Linux, read directly: ~0.3 us a call here
    # against ~3.7 us for process_time (it matters in OMPL's termination condition).
    cpu_time = functools.partial(time.clock_gettime, time.CLOCK_PROCESS_CPUTIME_ID)
else:  # pragma: no cover - not Linux
    cpu_time = time.process_time


class ClockKind(str, enum.Enum):
    CPU = "cpu"
    WALL = "wall"


def read(kind: ClockKind | str) -> float:
    """The current reading of ``kind``'s clock (seconds; only differences mean anything)."""
    return cpu_time() if ClockKind(kind) is ClockKind.CPU else time.monotonic()


def wall_end(deadline: float | None) -> float:
    """The ``time.time()`` instant (a :class:`Budget`'s ``wall_end``) of a ``time.monotonic()``
    deadline; ``None``: ``inf``."""
    return math.inf if deadline is None else time.time() + (deadline - time.monotonic())


@dataclass(frozen=True)
class Budget:
    """A bound on some work: ``cpu_s`` seconds of the clock ``kind`` (counted by the
    process that starts it), and never past ``wall_end`` (``time.time()``; ``inf``: no
    wall bound).  Under the wall clock the whole bound is ``wall_end``."""

    kind: ClockKind
    cpu_s: float = math.inf
    wall_end: float = math.inf

    @staticmethod
    def of(kind: ClockKind | str, seconds: float, wall_end: float = math.inf) -> "Budget":
        """``seconds`` of ``kind``'s clock from now, capped at ``wall_end``."""
        kind = ClockKind(kind)
        if kind is ClockKind.WALL:
            return Budget(kind, math.inf, min(time.time() + seconds, wall_end))
        return Budget(kind, float(seconds), wall_end)

    def start(self) -> "Timer":
        return Timer(self)

    def capped(self, wall_end: float) -> "Budget":
        return Budget(self.kind, self.cpu_s, min(self.wall_end, wall_end))


class Timer:
    """A started :class:`Budget`: how much of it is left, in seconds."""

    def __init__(self, budget: Budget):
        self.budget = budget
        self.kind = budget.kind
        self._t0 = cpu_time() if budget.kind is ClockKind.CPU else 0.0

    def spent(self) -> float:
        """CPU seconds spent since the start (0 under the wall clock)."""
        return cpu_time() - self._t0 if self.kind is ClockKind.CPU else 0.0

    def left(self) -> float:
        wall = self.budget.wall_end - time.time()
        if self.kind is ClockKind.WALL:
            return wall
        return min(self.budget.cpu_s - (cpu_time() - self._t0), wall)

    def expired(self) -> bool:
        return self.left() <= 0

    @contextlib.contextmanager
    def paused(self):
        """CPU time spent inside is not counted (work that is not the budgeted search, e.g.
        a bound's proof); a wall-clock budget's end stays where it is."""
        t = cpu_time()
        try:
            yield
        finally:
            self._t0 += cpu_time() - t

    def push_time(self, cap: float) -> float:
        """A push-path query's bound: ``cap``, or what is left if less."""
        return max(0.0, min(cap, self.left()))


class RunMeter:
    """Time a multi-process search has spent, in its clock.

    Under ``wall``: elapsed seconds.  Under ``cpu``: the CPU seconds of this process and
    of the work its ``workers`` worker processes reported (:meth:`add_worker`), divided by
    ``workers`` — so on an idle machine with a core per worker it runs about as fast as
    the wall clock, and on a loaded one it slows down with the share of the cores the
    search gets.  With the work done in-process (``workers`` = 1) it is this process's
    CPU time, and nothing should be reported."""

    def __init__(self, kind: ClockKind | str, workers: int = 1):
        self.kind = ClockKind(kind)
        self.workers = max(1, int(workers))
        self.worker_s = 0.0
        self._t0 = read(self.kind)

    def add_worker(self, cpu_s: float) -> None:
        self.worker_s += max(0.0, float(cpu_s))

    @contextlib.contextmanager
    def paused(self):
        """Time spent inside (in the meter's clock) is not counted."""
        t = read(self.kind)
        try:
            yield
        finally:
            self._t0 += read(self.kind) - t

    def elapsed(self) -> float:
        own = read(self.kind) - self._t0
        if self.kind is ClockKind.WALL:
            return own
        return (own + self.worker_s) / self.workers
