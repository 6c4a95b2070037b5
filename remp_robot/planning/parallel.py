"""Worker processes for the planners, each with its own :class:`PlanningContext`.

OMPL objects cannot cross processes, so every worker builds the context once and runs
jobs ``fn(ctx, *args)`` sent to it over its own pipe.

* :class:`JobPool`: asynchronous jobs returning futures (PMMR's simulations), and
  :func:`decide_all`: one decision function run once per seed, all in parallel (HBFS's
  parallel searches); every call gets its own child ``SeedSequence``, so no two
  searches share a seed.

With one worker everything runs in-process (no pool), which keeps ``--workers 1``
runs reproducible for a seed.

Hygiene (no worker outlives the process that started it, whatever ends that process):

* Workers are started eagerly in ``__enter__`` by the calling thread, and each has its
  own duplex pipe; nothing is shared between workers (no common call queue, no feeder
  threads), so a worker's pipe reaches end-of-file as soon as the parent is gone.
  Forked workers close the parent-side pipe ends of their siblings they inherited.
* Workers are forked only while the process runs no other Python thread (native
  BLAS threads register their own fork handlers); otherwise they are started as fresh
  interpreters (``python -c ...``, only their pipe passed), which is safe whatever
  threads run.  Either way they are direct children of the planner's process.
* Every worker dies with its parent (:func:`remp_robot.procs.die_with_parent`, SIGKILL).
* Workers ignore SIGINT (Ctrl-C reaches the whole process group; the parent decides).
* ``__exit__`` ends every worker within a bound: idle ones are told to stop, busy ones
  (a result nobody waits for any more) are killed, and each is joined with a timeout.

There are no threads in the parent: results are read from the pipes while the caller
waits on them (:meth:`JobPool.wait`, ``Future.result`` through :meth:`JobPool.result`).
"""
from __future__ import annotations

import contextlib
import itertools
import math
import logging
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import Future

import numpy as np

from remp_robot.config import Config
from remp_robot.procs import Child, die_with_parent, set_nice, stop
from remp_robot.model.scene import Scene
from remp_robot.planning.clock import Budget, ClockKind, RunMeter, cpu_time
from remp_robot.planning.context import PlanningContext

log = logging.getLogger(__name__)

PARENT_POLL_S = 0.2  # the parent-pid watch's period
WORKER_NICE = 5  # procs.set_nice
STOP_JOIN_S = 1.0  # how long an idle worker may take to stop before it is killed
KILL_JOIN_S = 2.0
READY = "ready"
READY_BOUND_S = 300.0  # a worker that has not built its context by then is killed
WAIT_FACTOR = 30.0  # under the cpu clock, a decision is waited for this many times its CPU budget


class WorkerError(RuntimeError):
    """A job raised in a worker (the message names the original error)."""


# ---------------------------------------------------------------------- worker side
def _serve(conn, scene: Scene, cfg: Config, parent_pid: int) -> None:
    """A worker: build the context, then run ``(job_id, fn, args)`` until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    with contextlib.suppress(OSError):  # a worker writes nothing to the caller's stdout (it may be one JSON object)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
    die_with_parent(signal.SIGKILL, parent_pid, watch_s=PARENT_POLL_S)
    set_nice(max(WORKER_NICE, os.getpriority(os.PRIO_PROCESS, 0)))  # below the process that drives the arm
    ctx = PlanningContext(scene, cfg)
    try:
        conn.send(READY)
    except (BrokenPipeError, OSError):
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            break  # the parent is gone or closed the pipe
        if msg is None:
            break
        job_id, fn, args = msg
        try:
            out = ("ok", fn(ctx, *args))
        except Exception as e:  # noqa: BLE001 - reported to the caller, never lost
            out = ("error", f"{type(e).__name__}: {e}")
        try:
            conn.send((job_id, out))
        except (BrokenPipeError, OSError):
            break
    conn.close()


def _forked_main(conn, scene: Scene, cfg: Config, parent_pid: int, close_fds: tuple[int, ...]) -> None:
    for fd in close_fds:  # siblings' parent-side pipe ends inherited through fork
        with contextlib.suppress(OSError):
            os.close(fd)
    _serve(conn, scene, cfg, parent_pid)


def spawned_main(fd: int) -> None:
    """Entry of a worker started as a fresh interpreter: its set-up comes over the pipe."""
    conn = mpc.Connection(fd)
    try:
        scene, cfg, parent_pid = conn.recv()
    except (EOFError, OSError):
        return
    _serve(conn, scene, cfg, parent_pid)


def _can_fork() -> bool:
    """Forking is safe while no other Python thread runs (see the module docstring)."""
    return threading.active_count() == 1 and "fork" in mp.get_all_start_methods()


# ---------------------------------------------------------------------- parent side
class _Worker(Child):
    """One worker process (forked or spawned) and its pipe end."""

    def __init__(self, proc, conn):
        super().__init__(proc)
        self.conn = conn
        self.job: int | None = None  # the job it is running

    def release(self) -> None:
        self.conn.close()
        if not isinstance(self.proc, subprocess.Popen):
            try:
                self.proc.close()
            except ValueError:  # still running after SIGKILL and the join bound: very unlikely
                log.error("planner worker %s survived SIGKILL", self.pid)


def _fork_worker(scene: Scene, cfg: Config, inherited: list[int]) -> _Worker:
    mpctx = mp.get_context("fork")
    parent_end, child_end = mpctx.Pipe(duplex=True)
    close = tuple(inherited) + (parent_end.fileno(),)
    proc = mpctx.Process(target=_forked_main, name="remp-planner-worker", daemon=True,
                         args=(child_end, scene, cfg, os.getpid(), close))
    proc.start()
    child_end.close()
    return _Worker(proc, parent_end)


def _spawn_worker(scene: Scene, cfg: Config) -> _Worker:
    a, b = socket.socketpair()
    try:
        fd = b.fileno()
        # Ask for SIGKILL on the parent's death before anything slow (imports) happens.
        code = (f"from remp_robot.procs import die_with_parent\n"
                f"die_with_parent({int(signal.SIGKILL)}, {os.getpid()})\n"
                f"from remp_robot.planning.parallel import spawned_main\nspawned_main({fd})\n")
        proc = subprocess.Popen([sys.executable, "-c", code], pass_fds=(fd,), stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, close_fds=True)
    finally:
        b.close()
    conn = mpc.Connection(a.detach())
    conn.send((scene, cfg, os.getpid()))
    return _Worker(proc, conn)


class JobPool:
    """Asynchronous jobs ``fn(ctx, *args)`` on worker processes, each with its own context.

    ``submit`` returns a :class:`concurrent.futures.Future`; with one worker the job
    runs at once in-process and the future is already done (reproducible order).
    Results arrive while the caller waits: use :meth:`wait` / :meth:`result`.
    """

    def __init__(self, scene: Scene, cfg: Config, workers: int):
        self.scene = scene
        self.cfg = cfg
        self.workers = max(1, int(workers))
        self.ctx: PlanningContext | None = None
        self._procs: list[_Worker] = []
        self._queue: deque = deque()  # (job_id, fn, args) waiting for a free worker
        self._futures: dict[int, Future] = {}
        self._ids = itertools.count()
        self.start_method: str | None = None  # fork or spawn

    # ------------------------------------------------------------------ life cycle
    def __enter__(self) -> "JobPool":
        if self.workers == 1:
            self.ctx = PlanningContext(self.scene, self.cfg)
            return self
        self.start_method = "fork" if _can_fork() else "spawn"
        try:
            for _ in range(self.workers):
                if self.start_method == "fork":
                    self._procs.append(_fork_worker(self.scene, self.cfg, [w.conn.fileno() for w in self._procs]))
                else:
                    self._procs.append(_spawn_worker(self.scene, self.cfg))
            self._await_ready()
        except BaseException:
            self.close()
            raise
        log.debug("planner pool: %d workers (%s)", self.workers, self.start_method)
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _await_ready(self) -> None:
        """Wait (bounded) until every worker has built its context, so that the first
        decisions are not spent waiting for workers still importing (spawned ones)."""
        deadline = time.monotonic() + READY_BOUND_S
        waiting = {w.conn: w for w in self._procs}
        while waiting:
            left = deadline - time.monotonic()
            if left <= 0:
                raise WorkerError(f"{len(waiting)} planner worker(s) did not start within {READY_BOUND_S:g} s")
            for conn in mpc.wait(list(waiting), timeout=left):
                w = waiting.pop(conn)
                try:
                    msg = conn.recv()
                except (EOFError, OSError):
                    raise WorkerError(f"planner worker {w.pid} died while starting "
                                      f"(exit code {w.exitcode})") from None
                if msg != READY:
                    raise WorkerError(f"planner worker {w.pid} sent {msg!r} instead of starting")

    def close(self) -> None:
        """End every worker within a bound (see the module docstring)."""
        procs, self._procs = self._procs, []
        for w in procs:
            if w.job is None:
                with contextlib.suppress(OSError):  # BrokenPipeError is one
                    w.conn.send(None)
            else:
                w.kill()  # busy with a result nobody waits for
        stop(procs, STOP_JOIN_S, KILL_JOIN_S)
        for w in procs:
            w.release()
        for fut in self._futures.values():
            fut.cancel()
        self._futures.clear()
        self._queue.clear()

    # ------------------------------------------------------------------ jobs
    def submit(self, fn: Callable, *args) -> Future:
        fut: Future = Future()
        if not self._procs:
            if self.ctx is None:
                raise RuntimeError("JobPool used outside its `with` block")
            try:
                fut.set_result(fn(self.ctx, *args))
            except Exception as e:  # surfaced by fut.result(), as from a worker
                fut.set_exception(e)
            return fut
        job_id = next(self._ids)
        self._futures[job_id] = fut
        self._queue.append((job_id, fn, args))
        self._dispatch()
        return fut

    def _dispatch(self) -> None:
        for w in self._procs:
            if not self._queue:
                return
            if w.job is None:
                job_id, fn, args = self._queue.popleft()
                if self._futures.get(job_id) is None or self._futures[job_id].cancelled():
                    self._futures.pop(job_id, None)
                    continue
                try:
                    w.conn.send((job_id, fn, args))
                    w.job = job_id
                except (BrokenPipeError, OSError) as e:
                    self._fail(job_id, WorkerError(f"planner worker {w.pid} is gone ({e})"))

    def _fail(self, job_id: int, err: BaseException) -> None:
        fut = self._futures.pop(job_id, None)
        if fut is not None and not fut.done():
            fut.set_exception(err)

    def pump(self, timeout: float) -> None:
        """Read the results that arrive within ``timeout`` seconds (at least one wait)."""
        busy = [w for w in self._procs if w.job is not None]
        if not busy:
            return
        ready = mpc.wait([w.conn for w in busy], timeout=max(0.0, timeout))
        for w in busy:
            if w.conn not in ready:
                continue
            job_id = w.job
            try:
                got_id, (kind, value) = w.conn.recv()
            except (EOFError, OSError) as e:
                w.job = None
                self._procs.remove(w)  # a dead worker takes no more jobs
                w.wait(0.1)
                self._fail(job_id, WorkerError(f"planner worker {w.pid} died "
                                               f"(exit code {w.exitcode}): {type(e).__name__}"))
                w.release()
                continue
            w.job = None
            fut = self._futures.pop(got_id, None)
            if fut is None or fut.cancelled():
                continue
            if kind == "ok":
                fut.set_result(value)
            else:
                fut.set_exception(WorkerError(value))
        if not self._procs:
            for job_id, *_ in list(self._queue):
                self._fail(job_id, WorkerError("every planner worker died"))
            self._queue.clear()
        self._dispatch()

    def wait(self, futures: Iterable[Future], timeout: float) -> set[Future]:
        """Wait up to ``timeout`` seconds for at least one of ``futures``; returns the done ones."""
        futures = list(futures)
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            done = {f for f in futures if f.done()}
            left = deadline - time.monotonic()
            if done or left <= 0 or not futures:
                return done
            self.pump(left)

    def result(self, fut: Future, timeout: float):
        """``fut.result()`` within ``timeout`` seconds (``TimeoutError`` after it)."""
        if not self.wait([fut], timeout):
            raise TimeoutError("no result within the bound")
        return fut.result()

    def cancel(self, fut: Future) -> None:
        """Forget ``fut``: a queued job never runs, a running one's result is dropped."""
        fut.cancel()
        for job_id, f in list(self._futures.items()):
            if f is fut:
                self._futures.pop(job_id)
                break

    @property
    def in_process(self) -> bool:
        """Jobs run in this process (one worker): their CPU time is this process's."""
        return not self._procs

    @property
    def pids(self) -> list[int]:
        return [w.pid for w in self._procs]


def _decide(ctx: PlanningContext, fn: Callable, state: np.ndarray, seed: np.random.SeedSequence,
            budget: Budget, kwargs: dict):
    # A budget crosses processes as CPU seconds counted by the worker from its start
    # and an absolute wall end (time.time()).
    t0 = cpu_time()
    out = fn(ctx, state, np.random.default_rng(seed), budget, **kwargs)
    return out, cpu_time() - t0


def decide_all(pool: JobPool, fn: Callable, state: np.ndarray, seeds: list[np.random.SeedSequence],
               budget: Budget, meter: RunMeter | None = None, **kwargs) -> list:
    """``fn(ctx, state, rng, budget, **kwargs)`` once per worker, each with its own seed.

    One answer per worker; a worker that fails or overruns its bound (the budget's wall
    end, or under the cpu clock ``WAIT_FACTOR`` times its CPU seconds) by more than a
    second gives ``[]``.  ``meter``: the workers' CPU seconds are reported to it."""
    if budget.kind is ClockKind.WALL or not math.isfinite(budget.cpu_s):
        wait_end = budget.wall_end
    else:
        wait_end = min(budget.wall_end, time.time() + WAIT_FACTOR * budget.cpu_s)
    futures = [pool.submit(_decide, fn, state, s, budget, kwargs) for s in seeds[: pool.workers]]
    out = []
    for f in futures:
        try:
            answer, cpu_s = pool.result(f, max(0.0, wait_end - time.time()) + 1.0)
            out.append(answer)
            if meter is not None and not pool.in_process:
                meter.add_worker(cpu_s)
        except TimeoutError:
            log.warning("a search worker overran its bound; its answer is dropped")
            pool.cancel(f)
            out.append([])
        except Exception as e:  # a crashed worker or a raised error
            log.error("a search worker failed (%s: %s); its answer is dropped", type(e).__name__, e)
            out.append([])
    return out
