"""The planners' worker pool: results, errors, and no worker outliving its pool."""
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from remp_robot.config import Config
from remp_robot.planning import parallel
from remp_robot.planning.parallel import JobPool, WorkerError
from tests.conftest import make_scene, obj, rect
from tests.procs import alive, wait_gone


def _scene():
    return make_scene(obj("a", rect(0.1, 0.08), [0.2, 0.2, 0.0], [0.5, 0.3, 0.0]))


def _n_objects(ctx, k):
    return ctx.n * k


def _boom(ctx):
    raise ValueError("no such thing")


def _sleep(ctx, s):
    time.sleep(s)
    return s


@pytest.fixture(params=["fork", "spawn"])
def method(request, monkeypatch):
    """Both ways of starting workers: forked (no other thread) and fresh interpreters."""
    monkeypatch.setattr(parallel, "_can_fork", lambda: request.param == "fork")
    return request.param


def test_jobs_run_in_workers_and_errors_come_back(method):
    with JobPool(_scene(), Config(), 2) as pool:
        assert pool.start_method == method
        pids = pool.pids
        assert len(pids) == 2 and all(alive(p) for p in pids)
        futs = [pool.submit(_n_objects, k) for k in range(5)]  # more jobs than workers: queued
        assert [pool.result(f, 30.0) for f in futs] == [0, 1, 2, 3, 4]
        bad = pool.submit(_boom)
        with pytest.raises(WorkerError, match="ValueError: no such thing"):
            pool.result(bad, 30.0)
    assert wait_gone(pids, 5.0) == []


def _nice(ctx):
    import os

    return os.getpriority(os.PRIO_PROCESS, 0)


def test_workers_run_below_their_parent(method):
    """A planner worker yields the CPU to the process that drives the arm (procs.set_nice)."""
    import os

    mine = os.getpriority(os.PRIO_PROCESS, 0)
    with JobPool(_scene(), Config(), 2) as pool:
        got = [pool.result(pool.submit(_nice), 30.0) for _ in range(2)]
    assert got == [min(19, max(mine, parallel.WORKER_NICE))] * 2


def test_busy_workers_are_ended_on_exit(method):
    with JobPool(_scene(), Config(), 2) as pool:
        pids = pool.pids
        f = pool.submit(_sleep, 60.0)  # a result nobody will wait for
        assert not pool.wait([f], 0.2)
    assert wait_gone(pids, 5.0) == []  # killed, not waited for


def test_in_process_with_one_worker():
    with JobPool(_scene(), Config(), 1) as pool:
        assert pool.pids == []
        f = pool.submit(_n_objects, 3)
        assert f.done() and f.result() == 3


def test_an_exception_in_the_with_block_ends_the_workers(method):
    with pytest.raises(RuntimeError):
        with JobPool(_scene(), Config(), 2) as pool:
            pids = pool.pids
            raise RuntimeError("caller failed")
    assert wait_gone(pids, 5.0) == []


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
@pytest.mark.parametrize("threaded", [False, True])
def test_workers_die_with_a_killed_parent(tmp_path, sig, threaded):
    """The pool's owner is killed (no cleanup runs): its workers go within 2 s.

    ``threaded``: the owner runs another thread, so its workers are spawned, not forked."""
    script = tmp_path / "owner.py"
    script.write_text(textwrap.dedent(f"""
        import sys, threading, time
        sys.path.insert(0, {str(Path.cwd())!r})
        from remp_robot.config import Config
        from remp_robot.planning.parallel import JobPool
        from tests.planning.test_parallel import _scene, _sleep
        if __name__ == "__main__":
            if {threaded!r}:
                threading.Thread(target=time.sleep, args=(120,), daemon=True).start()
            with JobPool(_scene(), Config(), 2) as pool:
                pool.submit(_sleep, 60.0)
                print(pool.start_method, " ".join(map(str, pool.pids)), flush=True)
                time.sleep(120)
    """))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        how, *pids = proc.stdout.readline().split()
        assert how == ("spawn" if threaded else "fork")
        pids = [int(p) for p in pids]
        assert len(pids) == 2 and all(alive(p) for p in pids)
        proc.send_signal(sig)
        proc.wait(timeout=10)
        assert wait_gone(pids, 2.0) == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        proc.stdout.close()
