"""Process helpers for the tests that check no process outlives a command.

``psutil`` is used where installed; otherwise ``/proc`` is read directly.  A zombie
(dead, not yet reaped) does not count as alive: it holds no pipe and runs nothing.
"""
from __future__ import annotations

import os
import time

try:
    import psutil
except ImportError:  # pragma: no cover - depends on the environment
    psutil = None


def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, ppid, pgid) of ``pid``, or None when it is gone."""
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8", errors="replace") as f:
            data = f.read()
    except OSError:
        return None
    rest = data[data.rindex(")") + 2:].split()  # the command name may hold spaces
    return rest[0], int(rest[1]), int(rest[2])


def alive(pid: int) -> bool:
    if psutil is not None:
        try:
            return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")


def _pids() -> list[int]:
    if psutil is not None:
        return psutil.pids()
    return [int(p) for p in os.listdir("/proc") if p.isdigit()]


def group_members(pgid: int) -> list[int]:
    """Live processes of process group ``pgid``."""
    out = []
    for pid in _pids():
        st = _stat(pid)
        if st is not None and st[2] == pgid and st[0] not in ("Z", "X"):
            out.append(pid)
    return out


def descendants(pid: int) -> list[int]:
    """Live processes below ``pid`` (children, their children, ...)."""
    table = {}
    for p in _pids():
        st = _stat(p)
        if st is not None and st[0] not in ("Z", "X"):
            table[p] = st[1]
    out, frontier = [], {pid}
    while frontier:
        kids = {p for p, pp in table.items() if pp in frontier and p not in out}
        out.extend(sorted(kids))
        frontier = kids
    return out


def wait_gone(pids, bound_s: float) -> list[int]:
    """Poll until every pid is gone (or a zombie), at most ``bound_s``; the ones still alive."""
    deadline = time.monotonic() + bound_s
    left = [p for p in pids if alive(p)]
    while left and time.monotonic() < deadline:
        time.sleep(0.05)
        left = [p for p in left if alive(p)]
    return left


def wait_group_empty(pgid: int, bound_s: float) -> list[int]:
    """Poll until process group ``pgid`` has no live member, at most ``bound_s``."""
    deadline = time.monotonic() + bound_s
    left = group_members(pgid)
    while left and time.monotonic() < deadline:
        time.sleep(0.05)
        left = group_members(pgid)
    return left
