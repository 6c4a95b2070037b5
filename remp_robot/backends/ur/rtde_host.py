"""ur-rtde's interfaces, each hosted in a child process that the driver can always end.

Why: ur-rtde 1.6.5's Python bindings hold the GIL in every call, and several calls can
block for long or for ever once the link is lost (read from its source,
``src/rtde_control_interface.cpp``):

- ``receiveCallback`` (the control interface's receive thread) sets ``should_reconnect``
  on the first read error and never clears it; ``reconnect()`` runs in that same thread
  and ends with ``th_.start(receiveCallback)``, which cannot join the calling thread, so
  it starts a second receive thread and returns into the first one's loop, which - with
  the flag still set and the controller answering again - disconnects and reconnects
  again, round after round, each round one more thread on the same socket and a new
  ``robot_state_`` replacing the one the others read (the crashes seen here);
- any command sent while the RTDE link is down runs ``reconnect()`` in the calling (the
  Python) thread (``sendCommand``'s catch block), racing the receive thread's own;
  ``reconnect()`` waits for the first data package with no bound, the RTDE setup replies
  are read with no bound, ``disconnect()`` joins the receive thread with no bound;
- on a silent link (a pulled cable) the state freezes for ur-rtde's 2.5 s read deadline,
  and a command waits for the script's "done" against that frozen state for up to
  ``UR_EXECUTION_TIMEOUT`` (300 s).

A call that blocks holding the GIL cannot be rescued by a thread in the same process.
So each interface lives in its own child (:mod:`.rtde_child`); :class:`HostedInterface`
forwards method calls to it and waits for each answer with a bound; a call that does
not answer in time, or a lost link the driver notices, ends the child (``SIGKILL``),
which also ends ur-rtde's reconnect attempts: nothing re-uploads a script behind the
operator's back, and the driver tears down in bounded time.  A child that crashes
(a segmentation fault in ur-rtde) is a lost link, not a crashed run.
"""
from __future__ import annotations

import builtins
import contextlib
import functools
import os
import logging
import socket
import subprocess
import sys
import tempfile
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from remp_robot import procs

log = logging.getLogger(__name__)

CHILD = Path(__file__).with_name("rtde_child.py")
#: how long a broken pipe waits for the child to be reaped before blaming the pipe itself
PIPE_FAILURE_REAP_S = 1.0


def _log_lines(stream, prefix: str) -> None:
    """Each line a child printed (its output file, read from the start), logged at info."""
    with stream:
        stream.seek(0)
        for raw in stream:
            line = raw.decode("utf-8", "replace").rstrip()
            if line:
                log.info("%s: %s", prefix, line)


def _exception(type_name: str, message: str) -> Exception:
    """The child's exception as the same builtin type (ur-rtde's are ``RuntimeError``)."""
    cls = getattr(builtins, type_name, None)
    if isinstance(cls, type) and issubclass(cls, Exception) and cls is not Exception:
        try:
            return cls(message)
        except TypeError:
            pass
    return RuntimeError(message)


class HostedInterface:
    """An ur-rtde ``RTDEReceiveInterface`` or ``RTDEControlInterface`` in a child process,
    with the same method names; every call answers within ``call_timeout_s`` or raises
    ``RuntimeError`` (the child is then ended: later calls raise at once)."""

    def __init__(self, kind: str, host: str, frequency_hz: float = -1.0, *, start_timeout_s: float = 25.0,
                 call_timeout_s: float = 5.0):
        self.kind, self.host = kind, host
        self.call_timeout_s = float(call_timeout_s)
        self._lock = threading.Lock()
        self._seq = 0
        self._ended: str | None = None
        mine, theirs = socket.socketpair()
        try:
            # a process group of its own (the terminal's Ctrl-C is the driver's to handle), in the
            # driver's session: a session of its own is a scheduling group of its own where the
            # kernel groups by session (CONFIG_SCHED_AUTOGROUP), and there, on a loaded machine,
            # the child woke up to 1 s late (missed watchdog kicks); nor would the driver's nice
            # reach it
            # its console output (ur-rtde's "Reconnecting...", exception texts) is the log's, at
            # info (-v), never the operator's terminal: into a file, logged when the child ends (a
            # pipe and a reader thread stalled the RTDE streams for seconds on a loaded box)
            self._output = tempfile.TemporaryFile()
            self._proc = subprocess.Popen([sys.executable, "-I", str(CHILD), str(theirs.fileno()), str(os.getpid())],
                                          pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
                                          stdout=self._output, stderr=subprocess.STDOUT, **procs.OWN_GROUP)
        finally:
            theirs.close()
        self._conn = Connection(mine.detach())
        try:
            self._exchange(("make", kind, host, float(frequency_hz)), 0, start_timeout_s, "connecting")
        except BaseException:
            self.kill()
            raise

    @property
    def what(self) -> str:
        return f"ur-rtde's {self.kind} interface"

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        return functools.partial(self.call, name)

    def call(self, name: str, *args: Any, timeout_s: float | None = None) -> Any:
        """``name(*args)`` in the child; its exceptions come back as the same builtin type."""
        with self._lock:
            if self._ended is not None:
                raise RuntimeError(f"{self.what} is closed ({self._ended})")
            self._seq += 1
            return self._exchange((self._seq, name, args), self._seq,
                                  self.call_timeout_s if timeout_s is None else timeout_s, name)

    def call_many(self, names: tuple[str, ...], timeout_s: float | None = None) -> list[Any]:
        """Several argument-less calls in one exchange (one wake-up of the child, values
        read microseconds apart); each entry is its value or the exception it raised."""
        out = self.call("__many__", [(n, ()) for n in names], timeout_s=timeout_s)
        return [v[1] if v[0] == "ok" else _exception(v[1], v[2]) for v in out]

    def watchdog_kicks(self, interval_s: float, lease_s: float, timeout_s: float | None = None) -> int:
        """Kick the controller's watchdog from the child every ``interval_s`` while this
        side keeps calling (each call renews a lease of ``lease_s``); ``(0, 0)`` ends the
        kicks.  Returns the number of kicks the child has sent."""
        return int(self.call("__kick__", float(interval_s), float(lease_s), timeout_s=timeout_s))

    def _exchange(self, msg: tuple, seq: int, timeout_s: float, what: str) -> Any:
        deadline = time.monotonic() + timeout_s
        try:
            self._conn.send(msg)
            while True:   # answers to calls cut short (a KeyboardInterrupt mid-wait) are skipped
                left = deadline - time.monotonic()
                if left <= 0 or not self._conn.poll(left):
                    self.kill(f"{what} did not answer within {timeout_s:g} s")
                    raise RuntimeError(f"{self.what}: {what} did not answer within {timeout_s:g} s (ended it)")
                reply = self._conn.recv()
                if reply[0] == seq:
                    break
        except (EOFError, OSError) as e:
            # a dying child closes its pipe a moment before it can be reaped: wait for it
            # (bounded) so that a crash is named as a crash, not as a broken pipe
            try:
                code = self._proc.wait(timeout=PIPE_FAILURE_REAP_S)
            except subprocess.TimeoutExpired:
                code = None
            why = (f"its process ended (signal {-code})" if code is not None and code < 0 else
                   f"its process ended (exit {code})" if code is not None else f"its pipe failed: {e}")
            self.kill(why)
            raise RuntimeError(f"{self.what}: {what}: {why}") from None
        if reply[1] == "ok":
            return reply[2]
        raise _exception(reply[2], reply[3])

    def kill(self, why: str = "ended by the driver", grace_s: float = 0.0) -> None:
        """End the child (``SIGKILL`` now, or once ``grace_s`` has passed): its links close,
        its reconnects stop.  Takes no lock: a call waiting in another thread then fails at once."""
        if self._ended is None:
            self._ended = why
        if procs.stop([procs.Child(self._proc)], grace_s, 5.0):   # not reaped in 5 s: the kernel's, not ours
            log.warning("%s: pid %d not reaped after SIGKILL", self.what, self._proc.pid)
        with contextlib.suppress(OSError):
            self._conn.close()
        output, self._output = getattr(self, "_output", None), None
        if output is not None:
            with contextlib.suppress(OSError, ValueError):
                _log_lines(output, f"ur-rtde {self.kind} ({self.host})")

    def close(self, timeout_s: float = 2.0) -> None:
        """Let the child end by itself within ``timeout_s`` (after ``disconnect()``), else kill it."""
        if self._ended is not None:
            return
        with contextlib.suppress(RuntimeError):   # a call that fails has ended the child already
            self.call("__exit__", timeout_s=timeout_s)
        self.kill("closed", grace_s=timeout_s)


def _require_ur_rtde() -> None:
    """One line naming the extra when ur-rtde is missing (else the child's import error)."""
    from remp_robot.errors import require_modules

    require_modules(("rtde_receive", "rtde_control"), "the lab arm (--backend ur)", "ur-rtde", "lab")


class HostedRtdeFactory:
    """The real ur-rtde interfaces, each in a child process (:class:`HostedInterface`)."""

    def __init__(self, frequency_hz: float = -1.0, timeout_s: float = 5.0):
        _require_ur_rtde()
        self.frequency_hz = frequency_hz
        self.timeout_s = float(timeout_s)

    def receive(self, host: str) -> HostedInterface:
        return HostedInterface("receive", host, self.frequency_hz, start_timeout_s=2.0 * self.timeout_s + 5.0,
                               call_timeout_s=self.timeout_s)

    def control(self, host: str) -> HostedInterface:
        # the constructor: RTDE and dashboard handshakes (2.5 s read deadlines), the script
        # upload and ur-rtde's own 5 s wait for the script to run
        return HostedInterface("control", host, self.frequency_hz, start_timeout_s=4.0 * self.timeout_s + 5.0,
                               call_timeout_s=self.timeout_s)
