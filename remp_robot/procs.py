"""Child processes: dying with the parent, a group of one's own, a bounded stop, a leak check.

The one home of this machinery for every layer (the planner's worker pool, the ur-rtde
host, the benchmark's isolated runs, the emulator and Ray head commands).  Standard
library only, and cheap to import: a fresh interpreter calls :func:`die_with_parent`
before it imports anything slow.

Linux: ``PR_SET_PDEATHSIG`` and ``/proc``.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

PR_SET_PDEATHSIG = 1
#: ``Popen`` keywords for a process group of its own in the caller's session
#: (Ctrl-C at the terminal is then the caller's to pass on)
OWN_GROUP: dict[str, Any] = {"process_group": 0} if sys.version_info >= (3, 11) else {"preexec_fn": os.setpgrp}


# ----------------------------------------------------------------------- in the child
def die_with_parent(sig: int = signal.SIGTERM, parent_pid: int | None = None, watch_s: float = 0.0) -> None:
    """Ask the kernel for ``sig`` to this process when its parent dies (``PR_SET_PDEATHSIG``).

    Usable as a ``preexec_fn``.  With ``parent_pid``: exit at once when the parent is
    already gone (it died before the request took effect), and with ``watch_s > 0``
    also poll the parent's pid from a daemon thread every ``watch_s`` seconds and exit
    when it changes (where prctl is not available, or the parent was a thread that ended).
    """
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(0)
    if parent_pid is not None and watch_s > 0:
        def watch() -> None:
            while True:
                time.sleep(watch_s)
                if os.getppid() != parent_pid:
                    os._exit(0)

        threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def set_nice(value: int) -> bool:
    """Set the nice value of the calling thread (and of the threads and children it starts
    later: call it before starting any) to ``value``; ``False`` where refused (a value
    below the current one needs ``CAP_SYS_NICE``).

    Planner workers run at ``+5`` so that on a machine busy with planning the process that
    drives the arm (its RTDE link and watchdog) never waits for CPU; their budgets count
    CPU time or work, not wall time, so the plans are the same.  The emulated controller
    stands for hardware with a CPU of its own and asks for ``-5``."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, int(value))
        return True
    except (OSError, AttributeError):
        return False


# ----------------------------------------------------------------------- in the parent
class Child:
    """A child started by fork (``multiprocessing.Process``) or as a fresh interpreter
    (``subprocess.Popen``), with one way to ask after it, wait for it and kill it."""

    def __init__(self, proc: Any):
        self.proc, self.pid = proc, proc.pid
        self._popen = isinstance(proc, subprocess.Popen)

    def alive(self) -> bool:
        return self.proc.poll() is None if self._popen else self.proc.is_alive()

    @property
    def exitcode(self) -> int | None:
        return self.proc.returncode if self._popen else self.proc.exitcode

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` seconds for it to end; True when it has."""
        if self._popen:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=max(0.0, timeout))
        else:
            self.proc.join(timeout=max(0.0, timeout))
        return not self.alive()

    def kill(self) -> None:
        with contextlib.suppress(ProcessLookupError, OSError):
            self.proc.kill()


def stop(children: list[Child], grace_s: float, kill_wait_s: float = 2.0) -> list[Child]:
    """Wait up to ``grace_s`` in all for ``children`` to end by themselves, SIGKILL the
    rest and wait up to ``kill_wait_s`` for each; returns those still alive after that."""
    deadline = time.monotonic() + grace_s
    for c in children:
        c.wait(deadline - time.monotonic())
    for c in children:
        if c.alive():
            c.kill()
            c.wait(kill_wait_s)
    return [c for c in children if c.alive()]


# ----------------------------------------------------------------------- leak check
@dataclass(frozen=True)
class Proc:
    pid: int
    pgid: int
    sid: int
    name: str


def _read(pid_dir: Path) -> Proc | None:
    try:
        stat = (pid_dir / "stat").read_text()
    except OSError:
        return None
    # "pid (comm) state ppid pgrp session ...": comm may hold spaces and parentheses.
    head, _, tail = stat.rpartition(")")
    fields = tail.split()
    if len(fields) < 4 or fields[0] in ("Z", "X"):
        return None  # zombies are dead, awaiting their reaper
    name = head.partition("(")[2]
    return Proc(int(pid_dir.name), int(fields[2]), int(fields[3]), name)


def members(leader: int, exclude: int | None = None) -> list[Proc]:
    """Live processes whose process group or session is ``leader`` (``exclude``: one pid to skip)."""
    found = (_read(d) for d in Path("/proc").iterdir() if d.name.isdigit())
    return [p for p in found if p is not None and (p.pgid == leader or p.sid == leader) and p.pid != exclude]


def kill_all(leader: int) -> None:
    """SIGKILL every process of the group and the session ``leader``, then the group itself
    (the caller last: it may be the leader, killing its own run)."""
    for p in members(leader, exclude=os.getpid()):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(p.pid, signal.SIGKILL)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(leader, signal.SIGKILL)


def left_behind(leader: int, grace_s: float = 1.0) -> list[Proc]:
    """What is still alive in ``leader``'s group or session after ``grace_s`` (polled)."""
    deadline = time.monotonic() + grace_s
    while True:
        left = members(leader, exclude=os.getpid())
        if not left or time.monotonic() >= deadline:
            return left
        time.sleep(0.05)


def describe(procs: list[Proc], limit: int = 4) -> str:
    text = ", ".join(f"{p.pid} {p.name}" for p in procs[:limit])
    return text + (f" (+{len(procs) - limit} more)" if len(procs) > limit else "")
