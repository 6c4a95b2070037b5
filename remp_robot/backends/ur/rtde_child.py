"""The child process that hosts one ur-rtde interface (see :mod:`.rtde_host`).

Run as ``python -I rtde_child.py FD PARENT_PID``: standard library, ur-rtde and
:mod:`remp_robot.procs` only (from the tree this file is in), so it starts fast and
nothing of the parent's state comes along.  ``FD`` is one end of a socket pair
carrying :class:`multiprocessing.connection.Connection` messages:

- first ``("make", kind, host, frequency_hz)``, answered ``(0, "ok", None)`` once the
  interface (``receive`` or ``control``) is built, or ``(0, "err", type, message)``;
- then ``(seq, method, args)``, answered ``(seq, "ok", value)`` or ``(seq, "err", type, message)``;
- ``(seq, "__many__", (calls,))``: several ``(method, args)`` in one exchange (a poll of the
  state), answered ``(seq, "ok", [("ok", value) | ("err", type, message), ...])``;
- ``(seq, "__kick__", (interval_s, lease_s))``: the control interface's watchdog kicks
  (``kickWatchdog``) from a thread of this process every ``interval_s`` for as long as the
  parent keeps talking: every message from it renews a lease of ``lease_s``; with no
  message for that long the kicks stop (a hung driver is stopped by the controller's
  watchdog as a silent one is).  ``(0, 0)`` ends them.  Kicks from here depend on no wait
  of the parent (a poll, a Modbus read of the gripper) nor on its wake-ups; a command the
  parent sends counts as a kick (it is an input package too);
- ``(seq, "__exit__", ())``: answered, then the process ends.

The process dies with its parent (``PR_SET_PDEATHSIG``) and ends on end-of-file.  Its
stdout is its stderr: ur-rtde prints progress with ``std::cout``, which must not reach
the parent's stdout (``--json``).
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, Callable


@dataclass
class KickSchedule:
    """When the next watchdog kick is due (pure: the clock is the caller's).

    Armed with ``interval_s`` and ``lease_s``; ``renew(now)`` on every message of the
    parent, ``sent(now)`` after every input package (a kick or a command)."""

    interval_s: float = 0.0
    lease_s: float = 0.0
    lease_until: float = 0.0
    last_input: float = float("-inf")

    def arm(self, interval_s: float, lease_s: float, now: float) -> None:
        self.interval_s, self.lease_s = float(interval_s), float(lease_s)
        self.renew(now)

    @property
    def armed(self) -> bool:
        return self.interval_s > 0

    def renew(self, now: float) -> None:
        self.lease_until = now + self.lease_s

    def sent(self, now: float) -> None:
        self.last_input = now

    def due(self, now: float) -> bool:
        """A kick is due now: armed, the parent alive within its lease, and no input
        package sent for ``interval_s``."""
        return self.armed and now <= self.lease_until and now - self.last_input >= self.interval_s

    def wait_s(self, now: float) -> float:
        """How long the kicker may sleep before it looks again."""
        if not self.armed:
            return 1.0                      # arm() wakes the thread
        if now > self.lease_until:
            return 0.05
        return min(0.05, max(0.0, self.last_input + self.interval_s - now))


class Kicker:
    """A thread kicking ``iface.kickWatchdog`` on a :class:`KickSchedule`; every call into
    the interface (the parent's too) holds ``lock``: ur-rtde is not called from two
    threads at once."""

    def __init__(self, iface: Any, lock: threading.Lock, clock: Callable[[], float] = time.monotonic):
        self.iface, self.lock, self.clock = iface, lock, clock
        self.schedule = KickSchedule()
        self._cond = threading.Condition()
        self._stop = False
        self.kicks = 0
        self.error: str | None = None
        self._thread: threading.Thread | None = None

    def arm(self, interval_s: float, lease_s: float) -> None:
        with self._cond:
            self.schedule.arm(interval_s, lease_s, self.clock())
            if self.schedule.armed and self._thread is None:
                self._thread = threading.Thread(target=self._run, name="watchdog-kicker", daemon=True)
                self._thread.start()
            self._cond.notify()

    def renew(self) -> None:
        with self._cond:
            self.schedule.renew(self.clock())

    def sent(self) -> None:
        with self._cond:
            self.schedule.sent(self.clock())

    def close(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(5.0)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._stop and not self.schedule.due(self.clock()):
                    self._cond.wait(self.schedule.wait_s(self.clock()))
                if self._stop:
                    return
            with self.lock:
                try:
                    self.iface.kickWatchdog()
                except Exception as e:  # noqa: BLE001 - the parent sees the link through its own calls
                    self.error = f"{type(e).__name__}: {e}"
                    return
                self.kicks += 1
                self.sent()


def _make(kind: str, host: str, frequency_hz: float):
    if kind == "receive":
        import rtde_receive

        return rtde_receive.RTDEReceiveInterface(host, frequency_hz)
    if kind == "control":
        import rtde_control

        return rtde_control.RTDEControlInterface(host, frequency_hz)
    raise ValueError(f"unknown ur-rtde interface {kind!r}")


def _error(seq: int, e: BaseException) -> tuple:
    return (seq, "err", type(e).__name__, str(e))


_GETTERS = ("get", "is")


def _one(iface, name: str, args) -> tuple:
    try:
        return ("ok", getattr(iface, name)(*args))
    except Exception as e:  # noqa: BLE001
        return ("err", type(e).__name__, str(e))


def serve(conn: Connection) -> None:
    try:
        msg = conn.recv()
    except EOFError:
        return
    iface = None
    try:
        _, kind, host, frequency_hz = msg
        iface = _make(kind, host, float(frequency_hz))
        conn.send((0, "ok", None))
    except Exception as e:  # noqa: BLE001 - every failure goes back to the parent
        conn.send(_error(0, e))
        return
    lock = threading.Lock()
    kicker = Kicker(iface, lock)
    try:
        _serve_calls(conn, iface, lock, kicker)
    finally:
        kicker.close()


def _serve_calls(conn: Connection, iface: Any, lock: threading.Lock, kicker: Kicker) -> None:
    while True:
        try:
            seq, name, args = conn.recv()
        except EOFError:
            return
        kicker.renew()
        if name == "__exit__":
            conn.send((seq, "ok", None))
            return
        if name == "__kick__":
            kicker.arm(*args)
            conn.send((seq, "ok", kicker.kicks))
            continue
        if name == "__many__":
            with lock:
                out = [_one(iface, n, a) for n, a in args[0]]
            conn.send((seq, "ok", out))
            continue
        try:
            with lock:
                value = getattr(iface, name)(*args)
                if value is not False and not name.startswith(_GETTERS):
                    kicker.sent()        # a command sent an input package: as good as a kick
            conn.send((seq, "ok", value))
        except Exception as e:  # noqa: BLE001
            conn.send(_error(seq, e))


def main(argv: list[str]) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # a script under -I: this file's own tree
    from remp_robot.procs import die_with_parent

    die_with_parent(signal.SIGKILL, int(argv[2]))   # exits now if the parent is already gone
    os.dup2(2, 1)
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):   # the parent's to handle: it stops the arm
        signal.signal(sig, signal.SIG_IGN)                        # through this process, then ends it
    conn = Connection(int(argv[1]))
    try:
        serve(conn)
    finally:
        conn.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
