"""One planner run in a process of its own, killed whole at its wall-clock bound.

The run's child calls ``setsid()``: its pid names a process group and a session that
hold it and the planner's workers.  The supervisor (the bench, or a Ray task) waits for
the child's answer up to ``kill_after_s``, then SIGKILLs everything in that group and
session.  Whatever is still alive there a moment after a run that ended by itself is
*left behind*, and reported as such (the bench counts that run as failed).

The child also watches a *lifeline*: a pipe whose other end only the supervisor holds.
When the supervisor dies (SIGKILL, a lost Ray worker), the pipe reads end-of-file and
the child kills its own group and session, so no run outlives its supervisor.

Two ways to start the child, with the same protocol:

* :func:`call_forked`: ``fork`` (local benchmarks).  Planners registered at run time
  (tests, plug-ins) exist in the child, and nothing has to be pickled.
* :func:`call_spawned`: a fresh interpreter, ``python -m remp_robot.bench.child``
  (Ray tasks: forking a Ray worker, with its gRPC threads, is not safe).  The planner
  must be importable there: ``planner_module`` is imported before planning.
"""
from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import pickle
import subprocess
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from multiprocessing.connection import Connection

from remp_robot import procs
from remp_robot.config import Config
from remp_robot.model.io import plan_to_dict
from remp_robot.model.scene import Scene
from remp_robot.planning.api import PlanOptions

log = logging.getLogger(__name__)

EXIT_WAIT_S = 5.0  # how long a child that answered may take to exit
LEFT_BEHIND_GRACE_S = 1.0  # how long its processes may take to go after it exited


@dataclass(frozen=True)
class ChildResult:
    message: tuple | None  # what the child sent, None when it sent nothing
    wall_s: float
    exitcode: int | None
    timed_out: bool
    left_behind: str = ""  # processes alive in the run's group/session after it ended ("" = none)
    host: str = ""  # where it ran (Ray)


# ----------------------------------------------------------------------- in the child
def watch_lifeline(fd: int, leader: int) -> None:
    """Start a daemon thread that kills the group and session ``leader`` (the run's) when ``fd`` reads EOF."""

    def watch() -> None:
        try:
            while os.read(fd, 4096):
                pass
        except OSError:
            pass
        procs.kill_all(leader)  # the supervisor is gone: end the run, workers included

    threading.Thread(target=watch, name="bench-lifeline", daemon=True).start()


def plan(scene: Scene, planner: str, cfg: Config, options: PlanOptions) -> dict:
    """One planner run: the plan as a dict (what a run's child sends back)."""
    from remp_robot.planning.api import plan_scene

    return plan_to_dict(plan_scene(scene, planner, cfg, options))


def answer(conn: Connection, fn, args: tuple) -> None:
    """Send ``("ok", fn(*args), wall)`` or ``("error", message, traceback, wall)``."""
    # Whatever the run prints goes to stderr: the bench's stdout may be one JSON object.
    # The plain streams also sidestep any wrapper the parent had installed (a progress
    # display), whose locks a forked child must not touch.
    with contextlib.suppress(OSError):
        os.dup2(2, 1)
    sys.stdout = sys.stderr = sys.__stderr__
    t0 = time.perf_counter()
    try:
        conn.send(("ok", fn(*args), time.perf_counter() - t0))
    except BaseException as e:  # noqa: BLE001 - every failure becomes a row
        conn.send(("error", f"{type(e).__name__}: {e}", traceback.format_exc(), time.perf_counter() - t0))
    finally:
        conn.close()


# ----------------------------------------------------------------------- in the supervisor
def _supervise(child: procs.Child, recv: Connection, kill_after_s: float, t0: float) -> ChildResult:
    msg, timed_out, left = None, False, ""
    try:
        while True:
            wait = t0 + kill_after_s - time.monotonic()
            if wait <= 0:
                timed_out = True
                break
            if recv.poll(min(wait, 0.25)):
                try:
                    msg = recv.recv()
                except (EOFError, OSError, pickle.UnpicklingError):
                    msg = None  # the child died without (fully) answering
                break
            if not child.alive() and not recv.poll(0):
                break
    finally:
        wall = time.monotonic() - t0
        if not timed_out:
            if msg is not None:
                child.wait(EXIT_WAIT_S)  # let it exit on its own
            stray = procs.left_behind(child.pid, LEFT_BEHIND_GRACE_S)
            if stray:
                left = f"{len(stray)} process{'es' if len(stray) > 1 else ''} ({procs.describe(stray)})"
        procs.kill_all(child.pid)  # the overrunning run, or what a finished one left
        child.wait(5.0)
        recv.close()
    return ChildResult(msg, wall, child.exitcode, timed_out, left)


def call_forked(scene: Scene, planner: str, cfg: Config, options: PlanOptions, kill_after_s: float) -> ChildResult:
    """Run the planner in a forked child, killed after ``kill_after_s`` of wall-clock time."""
    return call_isolated(plan, (scene, planner, cfg, options), kill_after_s, "fork")


def call_spawned(scene: Scene, planner: str, planner_module: str, cfg: Config, options: PlanOptions,
                 kill_after_s: float) -> ChildResult:
    """Run the planner in a fresh ``python -m remp_robot.bench.child``, killed after ``kill_after_s``.

    The job goes to the child's stdin, which then stays open as its lifeline; the answer
    comes back on a pipe of its own (the planner may print to stdout).
    """
    r, w = os.pipe()
    job = pickle.dumps((scene, planner, planner_module, cfg, options, list(sys.path)))
    t0 = time.monotonic()
    try:
        popen = subprocess.Popen([sys.executable, "-m", "remp_robot.bench.child", str(w)], stdin=subprocess.PIPE,
                                 pass_fds=(w,), start_new_session=True, close_fds=True)
    except BaseException:
        os.close(r)
        raise
    finally:
        os.close(w)
    recv = Connection(r, writable=False)

    def feed() -> None:  # a thread: a child that never reads must not block the supervisor
        try:
            popen.stdin.write(job)
            popen.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            pass  # it died: supervision makes that a crash row

    threading.Thread(target=feed, name="bench-feed", daemon=True).start()
    try:
        return _supervise(procs.Child(popen), recv, kill_after_s, t0)
    finally:
        with contextlib.suppress(OSError):
            popen.stdin.close()
        if popen.poll() is None:
            procs.kill_all(popen.pid)
            popen.wait(5.0)


# ----------------------------------------------------------------------- any function
def _isolated_main(conn: Connection, life_r: Connection, life_w: Connection, fn, args: tuple) -> None:
    with contextlib.suppress(OSError):
        os.setsid()  # own group and session: a kill on overrun takes the run's workers too
    life_w.close()  # a forked child holds the supervisor's end too: only the supervisor may keep it open
    watch_lifeline(life_r.fileno(), os.getpid())
    answer(conn, fn, args)


def call_isolated(fn, args: tuple, kill_after_s: float, start: str = "fork") -> ChildResult:
    """``fn(*args)`` in a child of its own session, killed whole after ``kill_after_s``.

    The answer is ``("ok", value, wall)`` or ``("error", message, traceback, wall)``.
    ``start="spawn"`` where forking is unsafe (a Ray worker); ``fn`` and ``args`` must
    then pickle.  The lifeline is a pipe the supervisor holds open.
    """
    ctx = mp.get_context(start)
    recv, send = ctx.Pipe(duplex=False)
    life_r, life_w = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_isolated_main, args=(send, life_r, life_w, fn, args), daemon=False)
    t0 = time.monotonic()
    try:
        proc.start()
    finally:
        send.close()
        life_r.close()
    try:
        return _supervise(procs.Child(proc), recv, kill_after_s, t0)
    finally:
        life_w.close()
