"""Processes of one run: who is still in its process group or session, and killing them.

A benchmark run's child calls ``setsid()``, so the child's pid names both a process
group and a session.  The planner's workers stay in that group unless they make their
own, and in that session unless they call ``setsid()`` themselves.  After a run, any
live process that is still in either is a process the run left behind.

Read from ``/proc`` (Linux).  Zombies are left out: they are dead, awaiting their reaper.
"""
from __future__ import annotations

import contextlib
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path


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
        return None
    name = head.partition("(")[2]
    return Proc(int(pid_dir.name), int(fields[2]), int(fields[3]), name)


def members(leader: int, exclude: int | None = None) -> list[Proc]:
    """Live processes whose process group or session is ``leader`` (``exclude``: one pid to skip)."""
    found = (_read(d) for d in Path("/proc").iterdir() if d.name.isdigit())
    return [p for p in found if p is not None and (p.pgid == leader or p.sid == leader) and p.pid != exclude]


def kill_all(leader: int) -> None:
    """SIGKILL every process of the group and the session ``leader``, then the group itself.

    The caller is spared while it scans (it may be the leader, killing its own run), and
    dies with the group at the end if it is in it.
    """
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


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """Linux: ``sig`` to this process when its parent dies (``PR_SET_PDEATHSIG``); else nothing."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(sig), 0, 0, 0)


def describe(procs: list[Proc], limit: int = 4) -> str:
    text = ", ".join(f"{p.pid} {p.name}" for p in procs[:limit])
    return text + (f" (+{len(procs) - limit} more)" if len(procs) > limit else "")
