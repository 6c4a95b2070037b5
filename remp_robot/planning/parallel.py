"""Worker processes for the planners, each with its own :class:`PlanningContext`.

OMPL objects cannot cross processes, so every worker builds the context once (fork
start method, initializer) and runs jobs ``fn(ctx, *args)``.

* :class:`JobPool`: asynchronous jobs returning futures (PMMR's simulations).
* :class:`DecisionPool`: one decision function run once per seed, all in parallel
  (HBFS's parallel searches); every call gets its own child ``SeedSequence``, so no two
  searches share a seed.

With one worker everything runs in-process (no pool), which keeps ``--workers 1``
runs reproducible for a seed.
"""
from __future__ import annotations

import logging
import multiprocessing as mp
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, TimeoutError as FutureTimeout

import numpy as np

from remp_robot.config import Config
from remp_robot.model.scene import Scene
from remp_robot.planning.context import PlanningContext

log = logging.getLogger(__name__)

_worker_ctx: PlanningContext | None = None  # one per worker process, set by the initializer


def _init_worker(scene: Scene, cfg: Config) -> None:
    global _worker_ctx
    _worker_ctx = PlanningContext(scene, cfg)


def _call(fn: Callable, args: tuple):
    assert _worker_ctx is not None
    return fn(_worker_ctx, *args)


class JobPool:
    """Asynchronous jobs ``fn(ctx, *args)`` on worker processes, each with its own context.

    ``submit`` returns a :class:`concurrent.futures.Future`; with one worker the job
    runs at once in-process and the future is already done (reproducible order).
    """

    def __init__(self, scene: Scene, cfg: Config, workers: int):
        self.scene = scene
        self.cfg = cfg
        self.workers = max(1, int(workers))
        self.ctx: PlanningContext | None = None
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> "JobPool":
        if self.workers == 1:
            self.ctx = PlanningContext(self.scene, self.cfg)
        else:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=mp.get_context("fork"),
                initializer=_init_worker, initargs=(self.scene, self.cfg),
            )
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def submit(self, fn: Callable, *args) -> Future:
        if self._pool is not None:
            return self._pool.submit(_call, fn, args)
        fut: Future = Future()
        try:
            fut.set_result(fn(self.ctx, *args))
        except Exception as e:  # surfaced by fut.result(), as from a worker
            fut.set_exception(e)
        return fut


def _decide(ctx: PlanningContext, fn: Callable, state: np.ndarray, seed: np.random.SeedSequence,
            deadline_wall: float, kwargs: dict):
    # Deadlines cross processes as wall-clock times (monotonic clocks are per process).
    deadline = time.monotonic() + (deadline_wall - time.time())
    return fn(ctx, state, np.random.default_rng(seed), deadline, **kwargs)


class DecisionPool(JobPool):
    """``decide(state, seeds, deadline)`` → one answer per worker (failed workers give ``[]``)."""

    def __init__(self, fn: Callable, scene: Scene, cfg: Config, workers: int):
        super().__init__(scene, cfg, workers)
        self.fn = fn

    def decide(self, state: np.ndarray, seeds: list[np.random.SeedSequence], deadline: float,
               **kwargs) -> list:
        wall = time.time() + (deadline - time.monotonic())
        futures = [self.submit(_decide, self.fn, state, s, wall, kwargs) for s in seeds[: self.workers]]
        out = []
        for f in futures:
            try:
                out.append(f.result(timeout=max(0.0, deadline - time.monotonic()) + 1.0))
            except FutureTimeout:
                log.warning("a search worker overran its deadline; its answer is dropped")
                f.cancel()
                out.append([])
            except Exception as e:  # a crashed worker (e.g. BrokenProcessPool) or a raised error
                log.error("a search worker failed (%s: %s); its answer is dropped", type(e).__name__, e,
                          exc_info=e)
                out.append([])
        return out
