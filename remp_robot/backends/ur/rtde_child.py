"""The child process that hosts one ur-rtde interface (see :mod:`.rtde_host`).

Run as ``python -I rtde_child.py FD``: standard library and ur-rtde only, so it starts
fast and nothing of the parent's state comes along.  ``FD`` is one end of a socket pair
carrying :class:`multiprocessing.connection.Connection` messages:

- first ``("make", kind, host, frequency_hz)``, answered ``(0, "ok", None)`` once the
  interface (``receive`` or ``control``) is built, or ``(0, "err", type, message)``;
- then ``(seq, method, args)``, answered ``(seq, "ok", value)`` or ``(seq, "err", type, message)``;
- ``(seq, "__many__", (calls,))``: several ``(method, args)`` in one exchange (a poll of the
  state), answered ``(seq, "ok", [("ok", value) | ("err", type, message), ...])``;
- ``(seq, "__exit__", ())``: answered, then the process ends.

The process dies with its parent (``PR_SET_PDEATHSIG``) and ends on end-of-file.  Its
stdout is its stderr: ur-rtde prints progress with ``std::cout``, which must not reach
the parent's stdout (``--json``).
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
from multiprocessing.connection import Connection

PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass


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
    while True:
        try:
            seq, name, args = conn.recv()
        except EOFError:
            return
        if name == "__exit__":
            conn.send((seq, "ok", None))
            return
        if name == "__many__":
            conn.send((seq, "ok", [_one(iface, n, a) for n, a in args[0]]))
            continue
        try:
            conn.send((seq, "ok", getattr(iface, name)(*args)))
        except Exception as e:  # noqa: BLE001
            conn.send(_error(seq, e))


def main(argv: list[str]) -> int:
    _die_with_parent()
    os.dup2(2, 1)
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):   # the parent's to handle: it stops the arm
        signal.signal(sig, signal.SIG_IGN)                        # through this process, then ends it
    conn = Connection(int(argv[1]))
    if os.getppid() == 1:
        return 0
    try:
        serve(conn)
    finally:
        conn.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
